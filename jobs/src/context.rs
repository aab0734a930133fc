//! What a running job's handler sees: progress reporting and the cancel flag, as a
//! [`capgrasp_models::task::Task`] so every library computation can take it directly.
//!
//! The handler runs on a blocking thread and never waits on the database: `progress`
//! only records the latest value, and the worker's supervisor (on the async side)
//! persists it a few times per second, renews the lease and polls the cancel flag.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use capgrasp_models::task::Task;
use sqlx::SqlitePool;

use crate::kind::JobFailure;

use crate::record::JobId;

/// Shared between the handler thread and the supervisor.
#[derive(Debug, Default)]
pub(crate) struct RunState {
    /// Latest progress not yet persisted.
    pub(crate) pending_progress: Mutex<Option<(f64, String)>>,
    /// The user asked to cancel (seen in the database).
    pub(crate) cancel_requested: AtomicBool,
    /// This worker no longer owns the job (lease lost or released at shutdown): stop and
    /// discard the output.
    pub(crate) lost: AtomicBool,
}

/// The database and runtime a handler may use to read its inputs.
#[derive(Debug, Clone)]
pub(crate) struct Io {
    pub(crate) db: SqlitePool,
    pub(crate) runtime: tokio::runtime::Handle,
}

/// The running job, handed to [`crate::JobKind::run`].
#[derive(Debug)]
pub struct JobContext {
    job_id: JobId,
    attempt: u32,
    pub(crate) state: std::sync::Arc<RunState>,
    io: Option<Io>,
    /// The job record's project (`None` for a job outside projects).
    project_id: Option<String>,
}

impl JobContext {
    pub(crate) fn new(
        job_id: JobId,
        attempt: u32,
        state: std::sync::Arc<RunState>,
        io: Option<Io>,
    ) -> Self {
        Self {
            job_id,
            attempt,
            state,
            io,
            project_id: None,
        }
    }

    /// The same context for a job placed in `project_id`: the kinds read only rows of
    /// that project, and its datasets and weights from its folder.
    pub fn in_project(mut self, project_id: Option<String>) -> Self {
        self.project_id = project_id;
        self
    }

    /// A context not attached to any queue (for calling a kind's handler directly in tests
    /// or from the CLI): progress goes nowhere and it is never cancelled. With `db`, the
    /// handler can read its inputs (call it off the async threads, e.g. in `spawn_blocking`).
    pub fn detached(job_id: JobId, db: Option<(SqlitePool, tokio::runtime::Handle)>) -> Self {
        let io = db.map(|(db, runtime)| Io { db, runtime });
        Self::new(job_id, 1, Default::default(), io)
    }

    /// Run a database read from the handler's blocking thread, e.g.
    /// `ctx.read(|db| async move { grasps_of(&db, id).await })`. Reads only: results are
    /// written in [`crate::JobKind::commit`], inside the completion transaction.
    pub fn read<T, E, F, Fut>(&self, f: F) -> Result<T, JobFailure>
    where
        F: FnOnce(SqlitePool) -> Fut,
        Fut: std::future::Future<Output = Result<T, E>>,
        E: Into<JobFailure>,
    {
        let io = self.io.as_ref().ok_or_else(|| {
            JobFailure::permanent("this job needs the database, but runs without one")
        })?;
        io.runtime.block_on(f(io.db.clone())).map_err(Into::into)
    }

    /// The project the job acts in (`None` for a job outside projects).
    pub fn project_id(&self) -> Option<&str> {
        self.project_id.as_deref()
    }

    pub fn job_id(&self) -> JobId {
        self.job_id
    }

    /// 1 for the first attempt.
    pub fn attempt(&self) -> u32 {
        self.attempt
    }

    /// Whether the stop comes from a user's cancel request (as opposed to this worker
    /// losing the job).
    pub fn cancel_requested(&self) -> bool {
        self.state.cancel_requested.load(Ordering::Relaxed)
    }
}

impl Task for JobContext {
    fn progress(&self, fraction: f64, message: &str) {
        let fraction = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
        if let Ok(mut pending) = self.state.pending_progress.lock() {
            *pending = Some((fraction, message.to_owned()));
        }
    }

    fn is_cancelled(&self) -> bool {
        self.state.cancel_requested.load(Ordering::Relaxed)
            || self.state.lost.load(Ordering::Relaxed)
    }
}
