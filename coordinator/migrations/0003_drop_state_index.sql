-- Leasing must walk pending jobs in id order (jobs_pending_by_id). With this index present
-- the planner chose it for `state = 'pending' AND not_before_ms <= ?` and then sorted every
-- pending job to find the first few: O(pending) per acquire. Nothing else needs it.
DROP INDEX IF EXISTS jobs_by_state;
