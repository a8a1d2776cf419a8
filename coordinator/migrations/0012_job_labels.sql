-- Each job's design as a column (issue 31): `status --by design` read it from the spec's
-- JSON (`$.design`, `$.design_index`), which a general training job does not have, so
-- those counted under their phase. The labels are common's (`JobSpec::labels`): the
-- store fills this column and `method` from them, at submission and, for the jobs already
-- stored, in this migration's transaction (`store::labels::backfill`, run after this
-- file); no query reads a spec's JSON again. No index: counting by design is a scan of
-- the jobs, and an index would be one more entry every lease and result updates.
ALTER TABLE jobs ADD COLUMN design INTEGER;
