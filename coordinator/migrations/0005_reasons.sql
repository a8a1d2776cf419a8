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
-- The retry policy per reason (the campaign's [jobs]: max_oom, max_timeout, max_lost;
-- max_attempts was there before) and each job's counts against it.
ALTER TABLE jobs ADD COLUMN ooms INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN timeouts INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN max_oom INTEGER NOT NULL DEFAULT 2;
ALTER TABLE jobs ADD COLUMN max_timeout INTEGER NOT NULL DEFAULT 10;
ALTER TABLE jobs ADD COLUMN max_lost INTEGER NOT NULL DEFAULT 25;
-- Whether SLURM was asked why a lost attempt's worker went silent (the poller asks once).
ALTER TABLE leases ADD COLUMN slurm_checked INTEGER NOT NULL DEFAULT 0;
