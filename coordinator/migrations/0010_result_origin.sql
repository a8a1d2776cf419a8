-- Exact reuse (issue 29): a result taken from another database (or results archive)
-- because its job's content key matched, instead of computed here, names where it came
-- from; '' for a result computed by this campaign's workers.
ALTER TABLE results ADD COLUMN origin TEXT NOT NULL DEFAULT '';
