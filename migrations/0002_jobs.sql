-- The durable job queue (crate capgrasp-jobs). Times are Unix epoch milliseconds (UTC):
-- leases and backoff need sub-second precision and integer comparisons.

CREATE TABLE jobs (
    id               TEXT PRIMARY KEY NOT NULL,          -- UUID v7 (time ordered): list cursor
    kind             TEXT NOT NULL,
    payload          TEXT NOT NULL CHECK (json_valid(payload)),
    status           TEXT NOT NULL DEFAULT 'queued'
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled', 'dead')),
    priority         INTEGER NOT NULL DEFAULT 0,         -- higher runs first
    attempts         INTEGER NOT NULL DEFAULT 0,         -- claims so far; also the lease fencing token
    max_attempts     INTEGER NOT NULL DEFAULT 3 CHECK (max_attempts >= 1),
    lease_owner      TEXT,                               -- worker id holding the job while running
    lease_expires_at INTEGER,
    heartbeat_at     INTEGER,
    progress         REAL NOT NULL DEFAULT 0 CHECK (progress >= 0 AND progress <= 1),
    progress_message TEXT NOT NULL DEFAULT '',
    result           TEXT CHECK (result IS NULL OR json_valid(result)), -- the kind's result (ids of rows it wrote)
    result_partial   INTEGER NOT NULL DEFAULT 0,         -- 1: result written by a cancelled run
    last_error       TEXT,
    errors           TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(errors)), -- [{attempt, at, message}]
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    run_after        INTEGER NOT NULL,                   -- not claimed before (retry backoff)
    idempotency_key  TEXT UNIQUE,
    created_by       TEXT,                               -- user id, when enqueued by a user
    project_id       TEXT,
    created_at       INTEGER NOT NULL,
    started_at       INTEGER,                            -- start of the latest attempt
    finished_at      INTEGER
);

-- Claiming: the best queued job that is due.
CREATE INDEX jobs_claim ON jobs (priority DESC, run_after, id) WHERE status = 'queued';
-- Lease expiry scan and per-kind running counts.
CREATE INDEX jobs_running ON jobs (kind, lease_expires_at) WHERE status = 'running';
CREATE INDEX jobs_project ON jobs (project_id, id);
CREATE INDEX jobs_status ON jobs (status, id);

-- Every state change and persisted progress, in commit order: the source of the SSE stream
-- (the id is the SSE event id, so `Last-Event-ID` resumes exactly where a client left off).
CREATE TABLE job_events (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id     TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    kind       TEXT NOT NULL,   -- queued, running, progress, cancel_requested, succeeded, failed, cancelled, dead
    data       TEXT NOT NULL CHECK (json_valid(data)),
    created_at INTEGER NOT NULL
);

CREATE INDEX job_events_job ON job_events (job_id, id);

-- Events are written by triggers so that they commit atomically with the change they
-- describe, whichever process or statement made it (claim, reaper, completion).
CREATE TRIGGER job_events_on_insert AFTER INSERT ON jobs
BEGIN
    INSERT INTO job_events (job_id, kind, data, created_at)
    VALUES (NEW.id, NEW.status,
            json_object('status', NEW.status, 'kind', NEW.kind, 'attempt', NEW.attempts,
                        'progress', NEW.progress, 'message', NEW.progress_message),
            CAST(unixepoch('subsec') * 1000 AS INTEGER));
END;

CREATE TRIGGER job_events_on_status AFTER UPDATE OF status ON jobs
WHEN NEW.status IS NOT OLD.status OR NEW.attempts IS NOT OLD.attempts
BEGIN
    INSERT INTO job_events (job_id, kind, data, created_at)
    VALUES (NEW.id, NEW.status,
            json_object('status', NEW.status, 'kind', NEW.kind, 'attempt', NEW.attempts,
                        'progress', NEW.progress, 'message', NEW.progress_message,
                        'error', NEW.last_error, 'result', json(NEW.result),
                        'partial', json(CASE NEW.result_partial WHEN 1 THEN 'true' ELSE 'false' END)),
            CAST(unixepoch('subsec') * 1000 AS INTEGER));
END;

CREATE TRIGGER job_events_on_progress AFTER UPDATE OF progress, progress_message ON jobs
WHEN NEW.status = 'running' AND OLD.status = 'running'
     AND (NEW.progress IS NOT OLD.progress OR NEW.progress_message IS NOT OLD.progress_message)
BEGIN
    INSERT INTO job_events (job_id, kind, data, created_at)
    VALUES (NEW.id, 'progress',
            json_object('status', NEW.status, 'attempt', NEW.attempts,
                        'progress', NEW.progress, 'message', NEW.progress_message),
            CAST(unixepoch('subsec') * 1000 AS INTEGER));
END;

CREATE TRIGGER job_events_on_cancel AFTER UPDATE OF cancel_requested ON jobs
WHEN NEW.cancel_requested = 1 AND OLD.cancel_requested = 0 AND NEW.status = 'running'
BEGIN
    INSERT INTO job_events (job_id, kind, data, created_at)
    VALUES (NEW.id, 'cancel_requested',
            json_object('status', NEW.status, 'attempt', NEW.attempts),
            CAST(unixepoch('subsec') * 1000 AS INTEGER));
END;
