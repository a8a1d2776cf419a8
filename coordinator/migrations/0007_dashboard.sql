-- What the dashboard (and `coordctl status`) count, kept cheap to count at any size.
-- No index is added that every lease or result would have to update: the two that
-- change replace one each.
-- Each job's method or variant (its phase for the others) as a column, in the phase
-- index beside the state: counts per phase and per method are both one walk of that
-- index instead of a parse of every job's spec.
ALTER TABLE jobs ADD COLUMN method TEXT;
UPDATE jobs SET method = COALESCE(json_extract(spec, '$.spec.method'), json_extract(spec, '$.spec.variant'), phase);
DROP INDEX jobs_by_phase;
CREATE INDEX jobs_by_phase ON jobs(phase, method, state);
-- The jobs that were ever preempted, lost, charged an attempt or lost CPU time: the
-- campaign's totals of those are sums over this partial index, which holds only them.
CREATE INDEX jobs_with_trouble_counts ON jobs(preemptions, expirations, attempts, wasted_seconds)
    WHERE preemptions > 0 OR expirations > 0 OR attempts > 0 OR wasted_seconds > 0;
-- The CPU time of all results, summed from the time index instead of the results'
-- payloads.
DROP INDEX results_by_time;
CREATE INDEX results_by_time ON results(created_ms, cpu_seconds);
-- The failures page: jobs with an error, grouped by message, and the jobs with an error
-- or an attempt that ended without a result, by id. Partial indexes: they hold only
-- those jobs, so both stay small however large the campaign.
CREATE INDEX jobs_with_error ON jobs(last_error) WHERE last_error IS NOT NULL;
CREATE INDEX jobs_troubled ON jobs(id) WHERE last_error IS NOT NULL OR last_reason IS NOT NULL;
