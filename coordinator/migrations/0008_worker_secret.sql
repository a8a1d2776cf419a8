-- Each registration's secret, kept as its SHA-256 in hex (issue 28, finding 7): every
-- lease RPC carries the secret with its worker_id, so a token holder cannot fail or
-- complete another worker's leases. Workers registered before this migration have none
-- and are refused until they register again.
ALTER TABLE workers ADD COLUMN secret_sha256 TEXT;
