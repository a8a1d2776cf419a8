-- Coordinator epochs (issue 30): every coordinator that starts over a replica
-- (`coordinator --replica DIR`) begins one, a restored one included. A lease records
-- the epoch that granted it and the newest that acted on it (adopted it); a result the
-- epoch that stored it. Without a replica no epoch is begun and all stay 0.
CREATE TABLE epochs (
    epoch       INTEGER PRIMARY KEY,
    replica_id  TEXT NOT NULL,
    host        TEXT NOT NULL,
    pid         INTEGER NOT NULL,
    restored    INTEGER NOT NULL,
    started_ms  INTEGER NOT NULL
);
ALTER TABLE leases ADD COLUMN granted_epoch INTEGER NOT NULL DEFAULT 0;
ALTER TABLE leases ADD COLUMN epoch INTEGER NOT NULL DEFAULT 0;
ALTER TABLE results ADD COLUMN epoch INTEGER NOT NULL DEFAULT 0;
