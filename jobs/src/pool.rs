//! The worker pool: claims jobs, runs each handler on a blocking thread, and supervises
//! it (lease heartbeats, throttled progress, cancel polling) from the async side.
//!
//! `capgrasp serve` starts one in-process; `capgrasp worker` runs one as its own process
//! on the same database. Any number of pools may share a database.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::{Semaphore, watch};
use tokio::task::JoinSet;

use crate::context::{Io, JobContext, RunState};
use crate::error::JobError;
use crate::kind::JobFailure;
use crate::queue::{Finish, Lease, LeaseState, Queue};
use crate::record::{JobRecord, JobStatus};

#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Jobs run at once by this pool.
    pub concurrency: usize,
    /// How often an idle pool looks for work enqueued by other processes (work enqueued
    /// through the same `Queue` wakes it at once).
    pub poll_interval: Duration,
    /// How often this pool re-queues jobs whose lease expired.
    pub reap_interval: Duration,
    /// This pool's lease owner name; a unique one is made when `None`.
    pub worker_id: Option<String>,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        Self {
            concurrency: std::thread::available_parallelism().map_or(1, |n| n.get()),
            poll_interval: Duration::from_millis(250),
            reap_interval: Duration::from_secs(1),
            worker_id: None,
        }
    }
}

/// What the pool did, for logs and the `worker` command's report.
#[derive(Debug, Default)]
pub struct PoolStats {
    pub claimed: AtomicU64,
    pub succeeded: AtomicU64,
    pub failed: AtomicU64,
    pub cancelled: AtomicU64,
    pub retried: AtomicU64,
    /// Attempts whose lease was lost before they finished (their output was discarded).
    pub lost: AtomicU64,
    /// Jobs handed back unfinished at shutdown.
    pub released: AtomicU64,
}

/// Counters at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PoolSnapshot {
    pub claimed: u64,
    pub succeeded: u64,
    pub failed: u64,
    pub cancelled: u64,
    pub retried: u64,
    pub lost: u64,
    pub released: u64,
}

impl PoolStats {
    pub fn snapshot(&self) -> PoolSnapshot {
        let get = |counter: &AtomicU64| counter.load(Ordering::Relaxed);
        PoolSnapshot {
            claimed: get(&self.claimed),
            succeeded: get(&self.succeeded),
            failed: get(&self.failed),
            cancelled: get(&self.cancelled),
            retried: get(&self.retried),
            lost: get(&self.lost),
            released: get(&self.released),
        }
    }
}

/// A running pool. Dropping it without [`WorkerPool::shutdown`] stops claiming at once;
/// running jobs then finish on their own or their leases expire.
pub struct WorkerPool {
    worker_id: String,
    stats: Arc<PoolStats>,
    stop: watch::Sender<bool>,
    abandon: watch::Sender<bool>,
    dispatcher: Option<tokio::task::JoinHandle<()>>,
}

impl WorkerPool {
    /// Start claiming and running jobs on the current Tokio runtime.
    pub fn start(queue: Queue, config: WorkerConfig) -> Result<Self, JobError> {
        if config.concurrency == 0 {
            return Err(JobError::InvalidRequest(
                "worker concurrency must be at least 1".into(),
            ));
        }
        let worker_id = config.worker_id.clone().unwrap_or_else(|| {
            let host = std::env::var("HOSTNAME")
                .ok()
                .or_else(|| std::fs::read_to_string("/proc/sys/kernel/hostname").ok())
                .map(|h| h.trim().to_owned())
                .filter(|h| !h.is_empty())
                .unwrap_or_else(|| "local".into());
            format!(
                "{host}:{}:{}",
                std::process::id(),
                &uuid::Uuid::new_v4().simple().to_string()[..8]
            )
        });
        let stats = Arc::new(PoolStats::default());
        let (stop, stop_rx) = watch::channel(false);
        let (abandon, abandon_rx) = watch::channel(false);
        let dispatcher = tokio::spawn(dispatch(
            queue,
            config,
            worker_id.clone(),
            stats.clone(),
            stop_rx,
            abandon_rx,
        ));
        Ok(Self {
            worker_id,
            stats,
            stop,
            abandon,
            dispatcher: Some(dispatcher),
        })
    }

    pub fn worker_id(&self) -> &str {
        &self.worker_id
    }

    pub fn stats(&self) -> PoolSnapshot {
        self.stats.snapshot()
    }

    /// Stop claiming, let running jobs finish for up to `grace`, then hand the rest back
    /// to the queue (re-queued at once, the attempt not counted) and stop their handlers.
    pub async fn shutdown(mut self, grace: Duration) -> PoolSnapshot {
        let _ = self.stop.send(true);
        if let Some(mut dispatcher) = self.dispatcher.take()
            && tokio::time::timeout(grace, &mut dispatcher).await.is_err()
        {
            let _ = self.abandon.send(true);
            let _ = dispatcher.await;
        }
        self.stats.snapshot()
    }
}

impl Drop for WorkerPool {
    fn drop(&mut self) {
        let _ = self.stop.send(true);
    }
}

async fn dispatch(
    queue: Queue,
    config: WorkerConfig,
    worker_id: String,
    stats: Arc<PoolStats>,
    mut stop: watch::Receiver<bool>,
    abandon: watch::Receiver<bool>,
) {
    let slots = Arc::new(Semaphore::new(config.concurrency));
    let mut running = JoinSet::new();
    let mut last_reap: Option<Instant> = None;
    let mut last_prune: Option<Instant> = None;
    tracing::info!(worker = %worker_id, concurrency = config.concurrency, "worker pool started");
    loop {
        if *stop.borrow() {
            break;
        }
        while running.try_join_next().is_some() {}
        if last_reap.is_none_or(|at| at.elapsed() >= config.reap_interval) {
            if let Err(e) = queue.reap_expired().await {
                tracing::warn!("reaping expired leases: {e}");
            }
            last_reap = Some(Instant::now());
        }
        let prune_every = queue.config().event_prune_interval;
        if queue.config().event_retention.is_some()
            && last_prune.is_none_or(|at| at.elapsed() >= prune_every)
        {
            if let Err(e) = queue.prune_events().await {
                tracing::warn!("pruning old job events: {e}");
            }
            last_prune = Some(Instant::now());
        }
        let permit = tokio::select! {
            permit = slots.clone().acquire_owned() => match permit {
                Ok(permit) => permit,
                Err(_) => break,
            },
            _ = stop.changed() => break,
        };
        let wait = match queue.claim(&worker_id).await {
            Ok(Some(job)) => {
                stats.claimed.fetch_add(1, Ordering::Relaxed);
                let queue = queue.clone();
                let owner = worker_id.clone();
                let stats = stats.clone();
                let abandon = abandon.clone();
                running.spawn(async move {
                    run_job(&queue, job, owner, &stats, abandon).await;
                    drop(permit);
                    // A finished job may unblock a kind at its concurrency limit.
                    queue.wake_workers().notify_one();
                });
                false
            }
            Ok(None) => true,
            Err(e) => {
                tracing::warn!("claiming a job: {e}");
                true
            }
        };
        if wait {
            tokio::select! {
                _ = queue.wake_workers().notified() => {}
                _ = tokio::time::sleep(config.poll_interval) => {}
                _ = stop.changed() => break,
            }
        }
    }
    while running.join_next().await.is_some() {}
    tracing::info!(worker = %worker_id, "worker pool stopped");
}

/// One attempt: run the handler on a blocking thread while supervising it, then record
/// the outcome.
async fn run_job(
    queue: &Queue,
    job: JobRecord,
    owner: String,
    stats: &PoolStats,
    mut abandon: watch::Receiver<bool>,
) {
    let lease = Lease {
        job_id: job.id,
        owner,
        attempt: job.attempts,
    };
    let Some(kind) = queue.kind(&job.kind) else {
        // Claims only select registered kinds; this is a registry changed under us.
        record_failure(
            queue,
            &lease,
            &job,
            JobFailure::retryable(format!("no handler for kind '{}'", job.kind)),
            stats,
        )
        .await;
        return;
    };
    let state = Arc::new(RunState::default());
    state
        .cancel_requested
        .store(job.cancel_requested, Ordering::Relaxed);
    let io = Io {
        db: queue.pool().clone(),
        runtime: tokio::runtime::Handle::current(),
    };
    let ctx = Arc::new(
        JobContext::new(job.id, job.attempts, state.clone(), Some(io))
            .in_project(job.project_id.clone()),
    );
    let handler = {
        let kind = kind.clone();
        let ctx = ctx.clone();
        let payload = job.payload.clone();
        tokio::task::spawn_blocking(move || kind.run(payload, &ctx))
    };
    tokio::pin!(handler);

    let config = queue.config().clone();
    let tick = config
        .cancel_poll_interval
        .min(config.progress_interval)
        .max(Duration::from_millis(10));
    let mut ticker = tokio::time::interval_at(tokio::time::Instant::now() + tick, tick);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last_heartbeat = Instant::now();
    let mut last_poll = Instant::now();
    let mut last_progress: Option<Instant> = None;
    // False once the pool handle is gone (dropped without shutdown): nothing can abandon us then.
    let mut abandon_open = true;

    let outcome = loop {
        tokio::select! {
            result = &mut handler => break Some(result),
            _ = ticker.tick() => {}
            changed = abandon.changed(), if abandon_open => {
                if changed.is_err() {
                    abandon_open = false;
                } else if *abandon.borrow() {
                    state.lost.store(true, Ordering::Relaxed);
                    match queue.release(&lease).await {
                        Ok(Finish::Recorded(_)) => {
                            stats.released.fetch_add(1, Ordering::Relaxed);
                            tracing::info!(job = %job.id, "handed back at shutdown");
                        }
                        Ok(Finish::LeaseLost) => {}
                        Err(e) => tracing::warn!(job = %job.id, "handing back at shutdown: {e}"),
                    }
                    // The handler sees `is_cancelled` and stops on its own; don't wait for it.
                    break None;
                }
                continue;
            }
        }
        // Progress, throttled: only the latest value is written.
        if last_progress.is_none_or(|at| at.elapsed() >= config.progress_interval) {
            let pending = state
                .pending_progress
                .lock()
                .ok()
                .and_then(|mut p| p.take());
            if let Some((fraction, message)) = pending {
                last_progress = Some(Instant::now());
                if let Err(e) = queue.persist_progress(&lease, fraction, &message).await {
                    tracing::warn!(job = %job.id, "persisting progress: {e}");
                }
            }
        }
        let lease_state = if last_heartbeat.elapsed() >= config.heartbeat_interval {
            last_heartbeat = Instant::now();
            last_poll = Instant::now();
            Some(queue.heartbeat(&lease).await)
        } else if last_poll.elapsed() >= config.cancel_poll_interval {
            last_poll = Instant::now();
            Some(queue.poll_lease(&lease).await)
        } else {
            None
        };
        match lease_state {
            Some(Ok(LeaseState::Held {
                cancel_requested: true,
            })) => {
                state.cancel_requested.store(true, Ordering::Relaxed);
            }
            Some(Ok(LeaseState::Lost)) => {
                tracing::warn!(job = %job.id, attempt = lease.attempt, "lease lost; stopping this attempt");
                state.lost.store(true, Ordering::Relaxed);
            }
            // A transient database error: keep going, the next heartbeat retries.
            Some(Err(e)) => tracing::warn!(job = %job.id, "checking lease: {e}"),
            Some(Ok(LeaseState::Held {
                cancel_requested: false,
            }))
            | None => {}
        }
    };

    let Some(outcome) = outcome else { return };
    if state.lost.load(Ordering::Relaxed) {
        stats.lost.fetch_add(1, Ordering::Relaxed);
        return;
    }
    let cancel_requested = state.cancel_requested.load(Ordering::Relaxed);
    let failure = match outcome {
        Ok(Ok(output)) => match queue
            .complete(&lease, &job, kind.as_ref(), output, cancel_requested)
            .await
        {
            Ok(Ok(Finish::Recorded(status))) => {
                count(stats, status);
                return;
            }
            Ok(Ok(Finish::LeaseLost)) => {
                stats.lost.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(job = %job.id, "lease lost before commit; result discarded");
                return;
            }
            Ok(Err(failure)) => failure,
            Err(e) => JobFailure::retryable(format!("committing the result: {e}")),
        },
        Ok(Err(JobFailure::Cancelled)) if !cancel_requested => {
            JobFailure::permanent("the handler stopped as cancelled although nobody cancelled it")
        }
        Ok(Err(failure)) => failure,
        Err(join) => {
            JobFailure::retryable(format!("the job handler panicked: {}", panic_message(join)))
        }
    };
    record_failure(queue, &lease, &job, failure, stats).await;
}

async fn record_failure(
    queue: &Queue,
    lease: &Lease,
    job: &JobRecord,
    failure: JobFailure,
    stats: &PoolStats,
) {
    match queue.fail(lease, job, &failure).await {
        Ok(Finish::Recorded(status)) => {
            if failure != JobFailure::Cancelled {
                tracing::warn!(job = %job.id, attempt = lease.attempt, %status, "job attempt failed: {failure}");
            }
            count(stats, status)
        }
        Ok(Finish::LeaseLost) => {
            stats.lost.fetch_add(1, Ordering::Relaxed);
        }
        // The lease will expire and the job be retried: nothing is lost.
        Err(e) => tracing::error!(job = %job.id, "recording failure '{failure}': {e}"),
    }
}

fn count(stats: &PoolStats, status: JobStatus) {
    let counter = match status {
        JobStatus::Succeeded => &stats.succeeded,
        JobStatus::Cancelled => &stats.cancelled,
        JobStatus::Queued | JobStatus::Running => &stats.retried,
        JobStatus::Failed | JobStatus::Dead => &stats.failed,
    };
    counter.fetch_add(1, Ordering::Relaxed);
}

fn panic_message(join: tokio::task::JoinError) -> String {
    match join.try_into_panic() {
        Ok(payload) => payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into()),
        Err(join) => join.to_string(),
    }
}
