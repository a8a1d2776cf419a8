-- Why each attempt ended without a result (issue 16): one reason per lease that ended
-- failed, released or expired (preempted, timeout, oom, node_fail, lost, app_error,
-- panic; names of common::attempt::Reason), with the error or panic message where there
-- is one; and each job's latest such reason, for status, resubmission and the history.
ALTER TABLE leases ADD COLUMN reason TEXT;
ALTER TABLE leases ADD COLUMN message TEXT;
ALTER TABLE leases ADD COLUMN ended_ms INTEGER;
ALTER TABLE jobs ADD COLUMN last_reason TEXT;
CREATE INDEX leases_reason ON leases(reason) WHERE reason IS NOT NULL;
CREATE INDEX leases_job ON leases(job_id);
