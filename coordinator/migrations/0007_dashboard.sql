-- The dashboard's failures page: jobs with an error, grouped by message, and the jobs
-- with an error or an attempt that ended without a result, by id. Partial indexes: they
-- hold only those jobs, so both stay small however large the campaign.
CREATE INDEX jobs_with_error ON jobs(last_error) WHERE last_error IS NOT NULL;
CREATE INDEX jobs_troubled ON jobs(id) WHERE last_error IS NOT NULL OR last_reason IS NOT NULL;
