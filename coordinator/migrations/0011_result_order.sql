-- The order results were stored in (issue 32): a follower of a running campaign (Python's
-- `Campaign.stream`, the dashboard's results page) reads "the results after the last one
-- read" along this column. Storing times cannot serve: a result's time is its request's,
-- taken before the group writer's transaction, so a later transaction can store an
-- earlier time, or the same millisecond with a smaller job id, and a reader that had
-- passed it would never see it (seen: 12 of 40,000 results missed under `coordctl
-- bench`). Every insert numbers its rows after the largest number stored, inside the
-- writer's transaction; results already stored are numbered by time and job.
ALTER TABLE results ADD COLUMN stored_order INTEGER NOT NULL DEFAULT 0;
UPDATE results SET stored_order = o.n
  FROM (SELECT job_id, ROW_NUMBER() OVER (ORDER BY created_ms, job_id) AS n FROM results) AS o
  WHERE results.job_id = o.job_id;
CREATE UNIQUE INDEX results_in_order ON results(stored_order);
