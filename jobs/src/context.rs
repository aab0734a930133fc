//! What a running job's handler sees: progress reporting and the cancel flag, as a
//! [`capgrasp_models::task::Task`] so every library computation can take it directly.
//!
//! The handler runs on a blocking thread and never waits on the database: `progress`
//! only records the latest value, and the worker's supervisor (on the async side)
//! persists it a few times per second, renews the lease and polls the cancel flag.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use capgrasp_models::task::Task;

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

/// The running job, handed to [`crate::JobKind::run`].
#[derive(Debug)]
pub struct JobContext {
    job_id: JobId,
    attempt: u32,
    pub(crate) state: std::sync::Arc<RunState>,
}

impl JobContext {
    pub(crate) fn new(job_id: JobId, attempt: u32, state: std::sync::Arc<RunState>) -> Self {
        Self {
            job_id,
            attempt,
            state,
        }
    }

    /// A context not attached to any queue (for calling a kind's handler directly in tests
    /// or from the CLI): progress goes nowhere and it is never cancelled.
    pub fn detached(job_id: JobId) -> Self {
        Self::new(job_id, 1, Default::default())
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
