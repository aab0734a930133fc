//! The durable queue over the `jobs` / `job_events` tables (migration `0002_jobs.sql`).
//!
//! Every state change is one fenced statement: an attempt is identified by
//! `(id, lease_owner, attempts)`, so a worker whose lease expired can neither renew,
//! report, nor complete the job once another worker claimed it.

use std::sync::{Arc, Weak};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use chrono::{DateTime, Utc};
use serde_json::Value;
use sqlx::sqlite::SqliteRow;
use sqlx::{Row, SqlitePool};
use tokio::sync::{Notify, broadcast};

use crate::error::JobError;
use crate::kind::{CommitContext, ErasedKind, ErasedOutput, JobFailure, Registry};
use crate::record::{
    AttemptError, JobEvent, JobFilter, JobId, JobPage, JobRecord, JobStatus, NewJob,
};

/// Timing of leases, retries, progress and events.
#[derive(Debug, Clone)]
pub struct QueueConfig {
    /// How long a claim is valid without a heartbeat. A killed worker's job is re-queued
    /// this long after its last heartbeat.
    pub lease: Duration,
    /// How often a running job's lease is renewed (well under `lease`).
    pub heartbeat_interval: Duration,
    /// Delay before the second attempt; doubles with every further attempt.
    pub backoff_base: Duration,
    pub backoff_max: Duration,
    /// Used when a [`NewJob`] leaves `max_attempts` unset.
    pub default_max_attempts: u32,
    /// How often a running job checks the database for a cancel request.
    pub cancel_poll_interval: Duration,
    /// Progress is persisted (and pushed to subscribers) at most this often per job.
    pub progress_interval: Duration,
    /// How often subscribers' feed looks for events written by other processes.
    pub event_poll_interval: Duration,
    /// Events of jobs that finished longer ago than this are deleted, all but each job's
    /// terminal event (`None`: kept forever). See [`Queue::prune_events`].
    pub event_retention: Option<Duration>,
    /// How often a worker pool prunes old events.
    pub event_prune_interval: Duration,
}

impl Default for QueueConfig {
    fn default() -> Self {
        Self {
            lease: Duration::from_secs(30),
            heartbeat_interval: Duration::from_secs(10),
            backoff_base: Duration::from_secs(2),
            backoff_max: Duration::from_secs(600),
            default_max_attempts: 3,
            cancel_poll_interval: Duration::from_millis(200),
            progress_interval: Duration::from_millis(250),
            event_poll_interval: Duration::from_millis(100),
            event_retention: Some(Duration::from_secs(30 * 24 * 3600)),
            event_prune_interval: Duration::from_secs(3600),
        }
    }
}

/// The most attempts a job may ask for.
pub const MAX_ATTEMPTS_LIMIT: u32 = 100;
const MAX_PAGE: u32 = 500;
const EVENT_BATCH: i64 = 1000;
const BROADCAST_CAPACITY: usize = 4096;
/// Events deleted per statement when pruning.
const PRUNE_BATCH: i64 = 5000;

/// One attempt's claim on a job: every update is conditioned on it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Lease {
    pub(crate) job_id: JobId,
    pub(crate) owner: String,
    pub(crate) attempt: u32,
}

/// What a heartbeat or cancel poll found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LeaseState {
    Held { cancel_requested: bool },
    Lost,
}

/// How a finished attempt was recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Finish {
    Recorded(JobStatus),
    /// The lease was no longer ours: nothing was written.
    LeaseLost,
}

/// The job queue. Cheap to clone; all clones share the pool and the event feed.
#[derive(Clone)]
pub struct Queue {
    inner: Arc<Inner>,
}

struct Inner {
    pool: SqlitePool,
    registry: Registry,
    limits_json: String,
    config: QueueConfig,
    events: broadcast::Sender<JobEvent>,
    /// Whether the feed task runs; async so `subscribe` can hold it while it reads the
    /// feed's starting cursor.
    feed_running: tokio::sync::Mutex<bool>,
    wake_feed: Arc<Notify>,
    wake_workers: Notify,
}

impl std::fmt::Debug for Queue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Queue")
            .field("registry", &self.inner.registry)
            .field("config", &self.inner.config)
            .finish()
    }
}

macro_rules! job_columns {
    () => {
        "id, kind, payload, status, priority, attempts, max_attempts, lease_owner, \
         lease_expires_at, heartbeat_at, progress, progress_message, result, result_partial, \
         last_error, errors, cancel_requested, run_after, idempotency_key, created_by, \
         project_id, created_at, started_at, finished_at"
    };
}

impl Queue {
    /// A queue over an open database (migrated by `capgrasp_store::connect`).
    pub fn new(pool: SqlitePool, registry: Registry, config: QueueConfig) -> Self {
        let limits_json = registry.limits_json();
        let (events, _) = broadcast::channel(BROADCAST_CAPACITY);
        Self {
            inner: Arc::new(Inner {
                pool,
                registry,
                limits_json,
                config,
                events,
                feed_running: tokio::sync::Mutex::new(false),
                wake_feed: Arc::new(Notify::new()),
                wake_workers: Notify::new(),
            }),
        }
    }

    /// Open (and migrate) the database at `url` and make a queue over it.
    pub async fn connect(
        url: &str,
        registry: Registry,
        config: QueueConfig,
    ) -> Result<Self, JobError> {
        let pool = capgrasp_store::connect(url).await.map_err(|e| match e {
            capgrasp_store::StoreError::Sqlx(e) => JobError::Database(e),
            other => JobError::Corrupt(other.to_string()),
        })?;
        Ok(Self::new(pool, registry, config))
    }

    pub fn pool(&self) -> &SqlitePool {
        &self.inner.pool
    }

    pub fn registry(&self) -> &Registry {
        &self.inner.registry
    }

    pub fn config(&self) -> &QueueConfig {
        &self.inner.config
    }

    /// Check `job` against its kind and store it. With an idempotency key already used
    /// for the same kind and payload, the first job is returned unchanged.
    pub async fn enqueue(&self, job: NewJob) -> Result<JobRecord, JobError> {
        let Some(kind) = self.inner.registry.get(&job.kind) else {
            return Err(JobError::UnknownKind {
                kind: job.kind,
                known: self
                    .inner
                    .registry
                    .names()
                    .into_iter()
                    .map(str::to_owned)
                    .collect(),
            });
        };
        if !job.payload.is_object() {
            return Err(JobError::InvalidPayload {
                kind: job.kind,
                message: "the payload must be a JSON object".into(),
            });
        }
        let references = kind
            .check(&job.payload, job.project_id.as_deref())
            .map_err(|message| JobError::InvalidPayload {
                kind: job.kind.clone(),
                message,
            })?;
        if let Some(project) = job.project_id.as_deref() {
            for reference in references {
                crate::kinds::check_reference(&self.inner.pool, project, reference).await?;
            }
        }
        let max_attempts = job
            .max_attempts
            .unwrap_or(self.inner.config.default_max_attempts);
        if !(1..=MAX_ATTEMPTS_LIMIT).contains(&max_attempts) {
            return Err(JobError::InvalidRequest(format!(
                "max_attempts must be between 1 and {MAX_ATTEMPTS_LIMIT}, got {max_attempts}"
            )));
        }
        if let Some(key) = &job.idempotency_key
            && (key.is_empty() || key.len() > 255)
        {
            return Err(JobError::InvalidRequest(
                "idempotency key must be 1 to 255 bytes".into(),
            ));
        }

        let id = uuid::Uuid::now_v7();
        let now = now_ms();
        let row = sqlx::query(concat!(
            "INSERT INTO jobs (id, kind, payload, priority, max_attempts, run_after, idempotency_key, \
             created_by, project_id, created_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?6) \
             ON CONFLICT (idempotency_key) DO NOTHING RETURNING ",
            job_columns!()
        ))
        .bind(id.to_string())
        .bind(&job.kind)
        .bind(job.payload.to_string())
        .bind(job.priority)
        .bind(max_attempts)
        .bind(now)
        .bind(&job.idempotency_key)
        .bind(&job.created_by)
        .bind(&job.project_id)
        .fetch_optional(&self.inner.pool)
        .await?;

        match row {
            Some(row) => {
                self.inner.wake_workers.notify_one();
                self.inner.wake_feed.notify_one();
                job_from_row(&row)
            }
            None => {
                // The key exists: a retry of the same request, or a conflicting reuse.
                let key = job.idempotency_key.unwrap_or_default();
                let row = sqlx::query(concat!(
                    "SELECT ",
                    job_columns!(),
                    " FROM jobs WHERE idempotency_key = ?1"
                ))
                .bind(&key)
                .fetch_one(&self.inner.pool)
                .await?;
                let existing = job_from_row(&row)?;
                if existing.kind == job.kind && existing.payload == job.payload {
                    Ok(existing)
                } else {
                    Err(JobError::IdempotencyConflict {
                        key,
                        existing: existing.id,
                    })
                }
            }
        }
    }

    pub async fn get(&self, id: JobId) -> Result<JobRecord, JobError> {
        let row = sqlx::query(concat!(
            "SELECT ",
            job_columns!(),
            " FROM jobs WHERE id = ?1"
        ))
        .bind(id.to_string())
        .fetch_optional(&self.inner.pool)
        .await?
        .ok_or(JobError::NotFound(id))?;
        job_from_row(&row)
    }

    /// Jobs matching `filter`, newest first, one page at a time.
    pub async fn list(&self, filter: &JobFilter) -> Result<JobPage, JobError> {
        let limit = filter.limit.unwrap_or(50);
        if !(1..=MAX_PAGE).contains(&limit) {
            return Err(JobError::InvalidRequest(format!(
                "limit must be between 1 and {MAX_PAGE}, got {limit}"
            )));
        }
        let project_ids = filter
            .project_ids
            .as_ref()
            .map(|ids| serde_json::to_string(ids).unwrap_or_else(|_| "[]".into()));
        let rows = sqlx::query(concat!(
            "SELECT ",
            job_columns!(),
            " FROM jobs WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR kind = ?2) \
             AND (?3 IS NULL OR project_id = ?3) \
             AND (?4 IS NULL OR project_id IN (SELECT value FROM json_each(?4))) \
             AND (?5 IS NULL OR created_by = ?5) AND (?6 IS NULL OR id < ?6) \
             ORDER BY id DESC LIMIT ?7"
        ))
        .bind(filter.status.map(JobStatus::as_str))
        .bind(&filter.kind)
        .bind(&filter.project_id)
        .bind(project_ids)
        .bind(&filter.created_by)
        .bind(filter.cursor.map(|id| id.to_string()))
        .bind(i64::from(limit) + 1)
        .fetch_all(&self.inner.pool)
        .await?;
        let mut jobs = rows
            .iter()
            .map(job_from_row)
            .collect::<Result<Vec<_>, _>>()?;
        let next_cursor = if jobs.len() > limit as usize {
            jobs.truncate(limit as usize);
            jobs.last().map(|job| job.id)
        } else {
            None
        };
        Ok(JobPage { jobs, next_cursor })
    }

    /// Cancel a job: a queued job is cancelled at once, a running one is asked to stop
    /// (its worker sees the flag within `cancel_poll_interval`). A finished job is
    /// returned unchanged.
    pub async fn cancel(&self, id: JobId) -> Result<JobRecord, JobError> {
        let row = sqlx::query(concat!(
            "UPDATE jobs SET \
               status = CASE WHEN status = 'queued' THEN 'cancelled' ELSE status END, \
               finished_at = CASE WHEN status = 'queued' THEN ?2 ELSE finished_at END, \
               cancel_requested = CASE WHEN status IN ('queued', 'running') THEN 1 ELSE cancel_requested END \
             WHERE id = ?1 RETURNING ",
            job_columns!()
        ))
        .bind(id.to_string())
        .bind(now_ms())
        .fetch_optional(&self.inner.pool)
        .await?
        .ok_or(JobError::NotFound(id))?;
        self.inner.wake_feed.notify_one();
        job_from_row(&row)
    }

    /// Live events of all jobs, as they commit (from this process and from any other
    /// worker process on the database). Filter by `job_id` on the receiving side. Must be
    /// called inside a Tokio runtime. Every event committed after this returns reaches the
    /// receiver, so "subscribe, then read the backlog with [`Queue::events_after`]" misses
    /// nothing. A receiver that lags behind gets `RecvError::Lagged`: catch up with
    /// [`Queue::events_after`].
    pub async fn subscribe(&self) -> Result<broadcast::Receiver<JobEvent>, JobError> {
        let receiver = self.inner.events.subscribe();
        let mut running = self.inner.feed_running.lock().await;
        if !*running {
            // The feed starts after the newest event committed now; reading that cursor
            // here (not in the spawned task) closes the window in which an event could
            // commit after the caller's backlog read but before the feed's first look.
            let start: Option<i64> = sqlx::query_scalar("SELECT max(id) FROM job_events")
                .fetch_one(&self.inner.pool)
                .await?;
            match tokio::runtime::Handle::try_current() {
                Ok(handle) => {
                    *running = true;
                    handle.spawn(run_feed(
                        Arc::downgrade(&self.inner),
                        self.inner.wake_feed.clone(),
                        start.unwrap_or(0),
                    ));
                }
                Err(_) => tracing::warn!(
                    "Queue::subscribe called outside a Tokio runtime: no live events"
                ),
            }
        }
        Ok(receiver)
    }

    /// Stored events of one job with an id above `after` (all when `None`), oldest first,
    /// at most `limit`: the backlog for an SSE client resuming with `Last-Event-ID`.
    pub async fn events_after(
        &self,
        job_id: JobId,
        after: Option<i64>,
        limit: u32,
    ) -> Result<Vec<JobEvent>, JobError> {
        let rows = sqlx::query(
            "SELECT id, job_id, kind, data, created_at FROM job_events \
             WHERE job_id = ?1 AND id > ?2 ORDER BY id LIMIT ?3",
        )
        .bind(job_id.to_string())
        .bind(after.unwrap_or(0))
        .bind(i64::from(limit.max(1)))
        .fetch_all(&self.inner.pool)
        .await?;
        rows.iter().map(event_from_row).collect()
    }

    /// Number of jobs in each status.
    pub async fn counts(&self) -> Result<Vec<(JobStatus, u64)>, JobError> {
        let rows = sqlx::query("SELECT status, count(*) FROM jobs GROUP BY status")
            .fetch_all(&self.inner.pool)
            .await?;
        rows.iter()
            .map(|row| {
                let status: String = row.try_get(0)?;
                let count: i64 = row.try_get(1)?;
                Ok((status.parse()?, count as u64))
            })
            .collect()
    }

    // ---- worker side ----

    pub(crate) fn kind(&self, name: &str) -> Option<Arc<dyn ErasedKind>> {
        self.inner.registry.get(name).cloned()
    }

    pub(crate) fn wake_workers(&self) -> &Notify {
        &self.inner.wake_workers
    }

    fn after_write(&self) {
        self.inner.wake_feed.notify_one();
    }

    /// Atomically take the best due job of a registered kind whose concurrency limit
    /// allows one more, in one statement.
    pub(crate) async fn claim(&self, owner: &str) -> Result<Option<JobRecord>, JobError> {
        let now = now_ms();
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = 'running', attempts = attempts + 1, lease_owner = ?1, \
               lease_expires_at = ?2 + ?3, heartbeat_at = ?2, started_at = ?2, finished_at = NULL, \
               progress = 0, progress_message = '' \
             WHERE id = ( \
               SELECT j.id FROM jobs j \
               WHERE j.status = 'queued' AND j.run_after <= ?2 \
                 AND j.kind IN (SELECT key FROM json_each(?4)) \
                 AND coalesce((SELECT count(*) FROM jobs r WHERE r.status = 'running' AND r.kind = j.kind) \
                              < (SELECT value FROM json_each(?4) WHERE key = j.kind), 1) \
               ORDER BY j.priority DESC, j.run_after, j.id LIMIT 1) \
             AND status = 'queued' \
             RETURNING ",
            job_columns!()
        ))
        .bind(owner)
        .bind(now)
        .bind(duration_ms(self.inner.config.lease))
        .bind(&self.inner.limits_json)
        .fetch_optional(&self.inner.pool)
        .await?;
        match row {
            Some(row) => {
                self.after_write();
                job_from_row(&row).map(Some)
            }
            None => Ok(None),
        }
    }

    /// Renew the lease; says whether it is still ours and whether cancel was requested.
    pub(crate) async fn heartbeat(&self, lease: &Lease) -> Result<LeaseState, JobError> {
        let now = now_ms();
        let row = sqlx::query(
            "UPDATE jobs SET heartbeat_at = ?4, lease_expires_at = ?4 + ?5 \
             WHERE id = ?1 AND lease_owner = ?2 AND attempts = ?3 AND status = 'running' \
             RETURNING cancel_requested",
        )
        .bind(lease.job_id.to_string())
        .bind(&lease.owner)
        .bind(lease.attempt)
        .bind(now)
        .bind(duration_ms(self.inner.config.lease))
        .fetch_optional(&self.inner.pool)
        .await?;
        Ok(match row {
            Some(row) => LeaseState::Held {
                cancel_requested: row.try_get::<bool, _>(0)?,
            },
            None => LeaseState::Lost,
        })
    }

    /// Read-only check of the cancel flag and lease ownership.
    pub(crate) async fn poll_lease(&self, lease: &Lease) -> Result<LeaseState, JobError> {
        let row = sqlx::query(
            "SELECT cancel_requested FROM jobs \
             WHERE id = ?1 AND lease_owner = ?2 AND attempts = ?3 AND status = 'running'",
        )
        .bind(lease.job_id.to_string())
        .bind(&lease.owner)
        .bind(lease.attempt)
        .fetch_optional(&self.inner.pool)
        .await?;
        Ok(match row {
            Some(row) => LeaseState::Held {
                cancel_requested: row.try_get::<bool, _>(0)?,
            },
            None => LeaseState::Lost,
        })
    }

    pub(crate) async fn persist_progress(
        &self,
        lease: &Lease,
        fraction: f64,
        message: &str,
    ) -> Result<(), JobError> {
        sqlx::query(
            "UPDATE jobs SET progress = ?4, progress_message = ?5 \
             WHERE id = ?1 AND lease_owner = ?2 AND attempts = ?3 AND status = 'running'",
        )
        .bind(lease.job_id.to_string())
        .bind(&lease.owner)
        .bind(lease.attempt)
        .bind(fraction)
        .bind(message)
        .execute(&self.inner.pool)
        .await?;
        self.after_write();
        Ok(())
    }

    /// Run the kind's commit step and mark the job finished in one transaction:
    /// `succeeded`, or `cancelled` with a partial result.
    pub(crate) async fn complete(
        &self,
        lease: &Lease,
        job: &JobRecord,
        kind: &dyn ErasedKind,
        output: ErasedOutput,
        partial: bool,
    ) -> Result<Result<Finish, JobFailure>, JobError> {
        // IMMEDIATE: take the write lock first, so the fence check below stays true
        // until commit and no other writer can interleave.
        let mut tx = self.inner.pool.begin_with("BEGIN IMMEDIATE").await?;
        let owned = sqlx::query(
            "SELECT 1 FROM jobs WHERE id = ?1 AND lease_owner = ?2 AND attempts = ?3 AND status = 'running'",
        )
        .bind(lease.job_id.to_string())
        .bind(&lease.owner)
        .bind(lease.attempt)
        .fetch_optional(&mut *tx)
        .await?;
        if owned.is_none() {
            tx.rollback().await?;
            return Ok(Ok(Finish::LeaseLost));
        }
        let mut cx = CommitContext {
            conn: &mut tx,
            job_id: job.id,
            project_id: job.project_id.as_deref(),
            created_by: job.created_by.as_deref(),
            partial,
        };
        let result = match kind.commit(output, &mut cx).await {
            Ok(result) => result,
            Err(failure) => {
                tx.rollback().await?;
                return Ok(Err(failure));
            }
        };
        let status = if partial {
            JobStatus::Cancelled
        } else {
            JobStatus::Succeeded
        };
        sqlx::query(
            "UPDATE jobs SET status = ?4, result = ?5, result_partial = ?6, \
               progress = CASE WHEN ?6 THEN progress ELSE 1 END, \
               progress_message = CASE WHEN ?6 THEN progress_message ELSE 'done' END, \
               finished_at = ?7, lease_owner = NULL, lease_expires_at = NULL \
             WHERE id = ?1 AND lease_owner = ?2 AND attempts = ?3 AND status = 'running'",
        )
        .bind(lease.job_id.to_string())
        .bind(&lease.owner)
        .bind(lease.attempt)
        .bind(status.as_str())
        .bind(result.to_string())
        .bind(partial)
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        self.after_write();
        Ok(Ok(Finish::Recorded(status)))
    }

    /// Record a failed attempt: re-queue with backoff, or `failed` / `dead` / `cancelled`.
    pub(crate) async fn fail(
        &self,
        lease: &Lease,
        job: &JobRecord,
        failure: &JobFailure,
    ) -> Result<Finish, JobError> {
        let now = now_ms();
        let (status, message) = match failure {
            JobFailure::Cancelled => (JobStatus::Cancelled, None),
            JobFailure::Permanent(message) => (JobStatus::Failed, Some(message.as_str())),
            JobFailure::Retryable(message) if lease.attempt >= job.max_attempts => {
                (JobStatus::Dead, Some(message.as_str()))
            }
            JobFailure::Retryable(message) => (JobStatus::Queued, Some(message.as_str())),
        };
        let error = message.map(|message| {
            serde_json::to_string(&AttemptError {
                attempt: lease.attempt,
                at: time_from_ms(now),
                message: message.to_owned(),
            })
            .unwrap_or_else(|_| "{}".into())
        });
        let run_after = now + backoff_ms(&self.inner.config, lease.attempt);
        let done = (status != JobStatus::Queued).then_some(now);
        let row = sqlx::query(
            "UPDATE jobs SET status = ?4, \
               last_error = coalesce(?5, last_error), \
               errors = CASE WHEN ?6 IS NULL THEN errors ELSE json_insert(errors, '$[#]', json(?6)) END, \
               run_after = CASE WHEN ?4 = 'queued' THEN ?7 ELSE run_after END, \
               finished_at = ?8, lease_owner = NULL, lease_expires_at = NULL \
             WHERE id = ?1 AND lease_owner = ?2 AND attempts = ?3 AND status = 'running' RETURNING id",
        )
        .bind(lease.job_id.to_string())
        .bind(&lease.owner)
        .bind(lease.attempt)
        .bind(status.as_str())
        .bind(message)
        .bind(error)
        .bind(run_after)
        .bind(done)
        .fetch_optional(&self.inner.pool)
        .await?;
        self.after_write();
        Ok(if row.is_some() {
            Finish::Recorded(status)
        } else {
            Finish::LeaseLost
        })
    }

    /// Give a job back without counting the attempt (worker shutting down).
    pub(crate) async fn release(&self, lease: &Lease) -> Result<Finish, JobError> {
        let row = sqlx::query(
            "UPDATE jobs SET status = 'queued', attempts = attempts - 1, lease_owner = NULL, \
               lease_expires_at = NULL, run_after = ?4 \
             WHERE id = ?1 AND lease_owner = ?2 AND attempts = ?3 AND status = 'running' RETURNING id",
        )
        .bind(lease.job_id.to_string())
        .bind(&lease.owner)
        .bind(lease.attempt)
        .bind(now_ms())
        .fetch_optional(&self.inner.pool)
        .await?;
        self.after_write();
        Ok(if row.is_some() {
            Finish::Recorded(JobStatus::Queued)
        } else {
            Finish::LeaseLost
        })
    }

    /// Re-queue (with backoff) every running job whose lease expired, i.e. whose worker
    /// died or hung; `dead` after `max_attempts`, `cancelled` if cancel was requested.
    /// Returns how many jobs were touched.
    pub async fn reap_expired(&self) -> Result<u64, JobError> {
        let now = now_ms();
        let config = &self.inner.config;
        let result = sqlx::query(
            "UPDATE jobs SET \
               status = CASE WHEN cancel_requested = 1 THEN 'cancelled' \
                             WHEN attempts >= max_attempts THEN 'dead' ELSE 'queued' END, \
               last_error = 'worker ' || coalesce(lease_owner, '?') || ' stopped renewing its lease (killed or hung)', \
               errors = json_insert(errors, '$[#]', json_object('attempt', attempts, 'at', ?2, \
                 'message', 'worker ' || coalesce(lease_owner, '?') || ' stopped renewing its lease (killed or hung)')), \
               run_after = ?1 + min(?3 * (1 << min(max(attempts - 1, 0), 20)), ?4), \
               finished_at = CASE WHEN cancel_requested = 1 OR attempts >= max_attempts THEN ?1 ELSE NULL END, \
               lease_owner = NULL, lease_expires_at = NULL \
             WHERE status = 'running' AND lease_expires_at < ?1",
        )
        .bind(now)
        .bind(time_from_ms(now).to_rfc3339_opts(chrono::SecondsFormat::Micros, true))
        .bind(duration_ms(config.backoff_base))
        .bind(duration_ms(config.backoff_max))
        .execute(&self.inner.pool)
        .await?;
        let touched = result.rows_affected();
        if touched > 0 {
            tracing::warn!(jobs = touched, "re-queued jobs whose worker lease expired");
            self.after_write();
            self.inner.wake_workers.notify_one();
        }
        Ok(touched)
    }
    /// Delete the events of jobs that finished more than `event_retention` ago, keeping
    /// each job's terminal event (so its final status, result and error stay readable
    /// over SSE). Runs in batches, so other writers are never held up for long. Returns
    /// how many events were deleted; 0 when retention is off.
    pub async fn prune_events(&self) -> Result<u64, JobError> {
        let Some(retention) = self.inner.config.event_retention else {
            return Ok(0);
        };
        let cutoff = now_ms().saturating_sub(duration_ms(retention));
        let mut deleted = 0;
        loop {
            let done = sqlx::query(
                "DELETE FROM job_events WHERE id IN ( \
                   SELECT e.id FROM jobs j JOIN job_events e ON e.job_id = j.id \
                   WHERE j.status IN ('succeeded', 'failed', 'cancelled', 'dead') \
                     AND j.finished_at < ?1 \
                     AND e.id < (SELECT max(t.id) FROM job_events t WHERE t.job_id = j.id \
                                 AND t.kind IN ('succeeded', 'failed', 'cancelled', 'dead')) \
                   LIMIT ?2)",
            )
            .bind(cutoff)
            .bind(PRUNE_BATCH)
            .execute(&self.inner.pool)
            .await?
            .rows_affected();
            deleted += done;
            if done < PRUNE_BATCH as u64 {
                break;
            }
        }
        if deleted > 0 {
            tracing::info!(events = deleted, "pruned events of long-finished jobs");
        }
        Ok(deleted)
    }
}

/// Pushes committed `job_events` rows to subscribers. One per queue while anyone listens;
/// woken at once by this process's writes, polling for other processes' writes.
async fn run_feed(inner: Weak<Inner>, wake: Arc<Notify>, start_after: i64) {
    let mut last_id = start_after;
    loop {
        let Some(queue) = inner.upgrade() else { return };
        {
            let mut running = queue.feed_running.lock().await;
            if queue.events.receiver_count() == 0 {
                *running = false;
                return;
            }
        }
        let poll = queue.config.event_poll_interval;
        let mut full_batch = false;
        let fetched = sqlx::query(
            "SELECT id, job_id, kind, data, created_at FROM job_events WHERE id > ?1 ORDER BY id LIMIT ?2",
        )
        .bind(last_id)
        .bind(EVENT_BATCH)
        .fetch_all(&queue.pool)
        .await
        .map(|rows| {
            full_batch = rows.len() as i64 == EVENT_BATCH;
            for row in &rows {
                match event_from_row(row) {
                    Ok(event) => {
                        last_id = event.id;
                        let _ = queue.events.send(event);
                    }
                    Err(e) => tracing::error!("skipping unreadable job event: {e}"),
                }
            }
        });
        if let Err(e) = fetched {
            tracing::warn!("job event feed: {e}");
        }
        drop(queue);
        if !full_batch {
            let _ = tokio::time::timeout(poll, wake.notified()).await;
        }
    }
}

pub(crate) fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

fn duration_ms(d: Duration) -> i64 {
    d.as_millis().min(i64::MAX as u128) as i64
}

/// Delay before the attempt after `attempt`: base * 2^(attempt-1), capped.
pub(crate) fn backoff_ms(config: &QueueConfig, attempt: u32) -> i64 {
    let factor = 1i64 << attempt.saturating_sub(1).min(20);
    duration_ms(config.backoff_base)
        .saturating_mul(factor)
        .min(duration_ms(config.backoff_max))
}

fn time_from_ms(ms: i64) -> DateTime<Utc> {
    DateTime::from_timestamp_millis(ms).unwrap_or_default()
}

fn opt_time(row: &SqliteRow, column: &str) -> Result<Option<DateTime<Utc>>, sqlx::Error> {
    Ok(row.try_get::<Option<i64>, _>(column)?.map(time_from_ms))
}

fn parse_id(text: &str) -> Result<JobId, JobError> {
    text.parse()
        .map_err(|e| JobError::Corrupt(format!("job id '{text}': {e}")))
}

fn parse_json(text: &str, what: &str) -> Result<Value, JobError> {
    serde_json::from_str(text).map_err(|e| JobError::Corrupt(format!("{what}: {e}")))
}

fn job_from_row(row: &SqliteRow) -> Result<JobRecord, JobError> {
    let status: String = row.try_get("status")?;
    let errors: String = row.try_get("errors")?;
    let result: Option<String> = row.try_get("result")?;
    Ok(JobRecord {
        id: parse_id(&row.try_get::<String, _>("id")?)?,
        kind: row.try_get("kind")?,
        payload: parse_json(&row.try_get::<String, _>("payload")?, "payload")?,
        status: status
            .parse()
            .map_err(|_| JobError::Corrupt(format!("status '{status}'")))?,
        priority: row.try_get("priority")?,
        attempts: row.try_get("attempts")?,
        max_attempts: row.try_get("max_attempts")?,
        lease_owner: row.try_get("lease_owner")?,
        lease_expires_at: opt_time(row, "lease_expires_at")?,
        heartbeat_at: opt_time(row, "heartbeat_at")?,
        progress: row.try_get("progress")?,
        progress_message: row.try_get("progress_message")?,
        result: result
            .as_deref()
            .map(|r| parse_json(r, "result"))
            .transpose()?,
        result_partial: row.try_get("result_partial")?,
        last_error: row.try_get("last_error")?,
        errors: serde_json::from_str(&errors)
            .map_err(|e| JobError::Corrupt(format!("errors: {e}")))?,
        cancel_requested: row.try_get("cancel_requested")?,
        run_after: time_from_ms(row.try_get("run_after")?),
        idempotency_key: row.try_get("idempotency_key")?,
        created_by: row.try_get("created_by")?,
        project_id: row.try_get("project_id")?,
        created_at: time_from_ms(row.try_get("created_at")?),
        started_at: opt_time(row, "started_at")?,
        finished_at: opt_time(row, "finished_at")?,
    })
}

fn event_from_row(row: &SqliteRow) -> Result<JobEvent, JobError> {
    Ok(JobEvent {
        id: row.try_get("id")?,
        job_id: parse_id(&row.try_get::<String, _>("job_id")?)?,
        kind: row.try_get("kind")?,
        data: parse_json(&row.try_get::<String, _>("data")?, "event data")?,
        created_at: time_from_ms(row.try_get("created_at")?),
    })
}
