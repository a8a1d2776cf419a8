-- goodbody store, schema version 1.
CREATE TABLE campaigns (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    name        TEXT NOT NULL UNIQUE,
    seed        INTEGER NOT NULL,
    source      TEXT NOT NULL,
    created_ms  INTEGER NOT NULL
);

CREATE TABLE jobs (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    campaign_id     INTEGER NOT NULL REFERENCES campaigns(id),
    key             TEXT NOT NULL UNIQUE,
    identity        TEXT NOT NULL,
    phase           TEXT NOT NULL,
    spec            TEXT NOT NULL,
    state           TEXT NOT NULL CHECK (state IN ('pending', 'leased', 'done', 'failed', 'cancelled')),
    attempts        INTEGER NOT NULL DEFAULT 0,
    max_attempts    INTEGER NOT NULL,
    backoff_ms      INTEGER NOT NULL,
    preemptions     INTEGER NOT NULL DEFAULT 0,
    expirations     INTEGER NOT NULL DEFAULT 0,
    leases          INTEGER NOT NULL DEFAULT 0,
    last_error      TEXT,
    not_before_ms   INTEGER NOT NULL DEFAULT 0,
    current_lease   INTEGER,
    wasted_seconds  REAL NOT NULL DEFAULT 0,
    updated_ms      INTEGER NOT NULL
);
CREATE INDEX jobs_by_state ON jobs(state, not_before_ms, id);
CREATE INDEX jobs_by_phase ON jobs(phase, state);

CREATE TABLE leases (
    id                  INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id              INTEGER NOT NULL REFERENCES jobs(id),
    attempt             INTEGER NOT NULL,
    worker_id           INTEGER NOT NULL,
    granted_ms          INTEGER NOT NULL,
    expires_ms          INTEGER NOT NULL,
    last_heartbeat_ms   INTEGER NOT NULL,
    last_checkpoint_ms  INTEGER,
    state               TEXT NOT NULL CHECK (state IN ('live', 'done', 'expired', 'released', 'failed', 'revoked'))
);
CREATE INDEX leases_live ON leases(state, expires_ms);

CREATE TABLE checkpoints (
    job_id      INTEGER PRIMARY KEY REFERENCES jobs(id),
    lease_id    INTEGER NOT NULL,
    version     INTEGER NOT NULL,
    data        BLOB NOT NULL,
    hash        TEXT NOT NULL,
    cpu_seconds REAL NOT NULL,
    base_cpu_seconds REAL NOT NULL DEFAULT 0,
    created_ms  INTEGER NOT NULL
);

CREATE TABLE results (
    job_id               INTEGER PRIMARY KEY REFERENCES jobs(id),
    lease_id             INTEGER NOT NULL,
    phase                TEXT NOT NULL,
    payload              TEXT NOT NULL,
    blob                 BLOB NOT NULL,
    worker_id            INTEGER NOT NULL,
    host                 TEXT NOT NULL,
    slurm_job_id         TEXT NOT NULL,
    slurm_array_job_id   TEXT NOT NULL,
    slurm_array_task_id  TEXT NOT NULL,
    slurm_restart_count  INTEGER NOT NULL,
    attempt              INTEGER NOT NULL,
    cpu_seconds          REAL NOT NULL,
    wall_seconds         REAL NOT NULL,
    build                TEXT NOT NULL,
    created_ms           INTEGER NOT NULL
);
CREATE INDEX results_by_time ON results(created_ms);

CREATE TABLE workers (
    id                   INTEGER PRIMARY KEY AUTOINCREMENT,
    host                 TEXT NOT NULL,
    pid                  INTEGER NOT NULL,
    slots                INTEGER NOT NULL,
    slurm_job_id         TEXT NOT NULL,
    slurm_array_job_id   TEXT NOT NULL,
    slurm_array_task_id  TEXT NOT NULL,
    slurm_restart_count  INTEGER NOT NULL,
    build                TEXT NOT NULL,
    registered_ms        INTEGER NOT NULL,
    last_seen_ms         INTEGER NOT NULL
);

CREATE TABLE counters (
    name   TEXT PRIMARY KEY,
    value  INTEGER NOT NULL
);
