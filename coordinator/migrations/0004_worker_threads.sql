-- One name per concept: the jobs a worker runs at once are its threads (the worker's
-- --threads flag), not slots.
ALTER TABLE workers RENAME COLUMN slots TO threads;
