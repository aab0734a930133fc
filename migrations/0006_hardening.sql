-- An Idempotency-Key whose first request is running holds a lease: the process running
-- it renews `lease_expires_at` while the handler runs. A key left in flight by a process
-- that died (kill -9, power loss) stops blocking retries once its lease has expired: the
-- next retry with the same request takes it over and runs. Rows from before this
-- migration have no lease and count as expired.
ALTER TABLE idempotency_keys ADD COLUMN lease_owner TEXT;
ALTER TABLE idempotency_keys ADD COLUMN lease_expires_at TEXT;
