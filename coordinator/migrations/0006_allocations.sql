-- Auto-allocation (issue 16): the worker arrays `coordctl alloc` submits to SLURM, so
-- that a restarted `coordctl alloc` (or one after a coordinator restart) adopts them
-- instead of submitting them again; and the one allocator allowed at a time.
-- A row is written before its sbatch call (state 'submitting', under the SLURM job name
-- it will carry), so an array whose sbatch answered but whose id was never recorded is
-- still found by name in SLURM's queue.
CREATE TABLE allocations (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    name           TEXT NOT NULL UNIQUE,
    slurm_job_id   TEXT NOT NULL DEFAULT '',
    tasks          INTEGER NOT NULL,
    cpus_per_task  INTEGER NOT NULL,
    state          TEXT NOT NULL CHECK (state IN ('submitting', 'queued', 'running', 'ended', 'cancelled', 'failed_to_start', 'submit_failed')),
    submitted_ms   INTEGER NOT NULL,
    ended_ms       INTEGER NOT NULL DEFAULT 0,
    message        TEXT NOT NULL DEFAULT ''
);
CREATE INDEX allocations_open ON allocations(state) WHERE state IN ('submitting', 'queued', 'running');
-- Which allocator holds the right to submit (`epoch` fences a superseded one), and a tag
-- unique to this database that every SLURM job name carries.
CREATE TABLE allocator (
    id         INTEGER PRIMARY KEY CHECK (id = 1),
    epoch      INTEGER NOT NULL,
    holder     TEXT NOT NULL,
    seen_ms    INTEGER NOT NULL,
    stale_ms   INTEGER NOT NULL,
    tag        TEXT NOT NULL
);
INSERT INTO allocator (id, epoch, holder, seen_ms, stale_ms, tag) VALUES (1, 0, '', 0, 0, lower(hex(randomblob(4))));
-- Workers by the SLURM array they run in (each allocation's workers and their leases).
CREATE INDEX workers_by_array ON workers(slurm_array_job_id);
