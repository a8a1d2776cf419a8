-- Leasing walks pending jobs in id order; this index serves it without a sort.
CREATE INDEX jobs_pending_by_id ON jobs(state, id);
CREATE INDEX results_by_lease ON results(lease_id);
