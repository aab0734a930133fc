//! Progress reporting and cooperative cancellation for long computations.
//!
//! Every long library function (evaluation, dataset generation, training, sampling,
//! benchmarks) takes a `&dyn Task`. The job worker implements it over the queue (progress
//! persisted, cancel flag polled), the CLI over a progress bar. Library code calls
//! [`Task::checkpoint`] at least once per second of work.

use std::sync::atomic::{AtomicBool, Ordering};

/// Returned by [`Task::checkpoint`] when the caller asked to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

pub trait Task: Sync {
    /// Report progress as a fraction in [0, 1] with a short human message.
    fn progress(&self, fraction: f64, message: &str);
    /// Whether the caller asked to stop.
    fn is_cancelled(&self) -> bool;
    /// Report progress, then return `Err(Cancelled)` if cancellation was requested.
    fn checkpoint(&self, fraction: f64, message: &str) -> Result<(), Cancelled> {
        self.progress(fraction, message);
        if self.is_cancelled() { Err(Cancelled) } else { Ok(()) }
    }
}

/// A task that reports nowhere and is never cancelled (tests, embedded use).
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl Task for Silent {
    fn progress(&self, _fraction: f64, _message: &str) {}
    fn is_cancelled(&self) -> bool {
        false
    }
}

/// A task cancelled by flipping a flag from another thread.
#[derive(Debug, Default)]
pub struct CancelFlag(AtomicBool);

impl CancelFlag {
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl Task for CancelFlag {
    fn progress(&self, _fraction: f64, _message: &str) {}
    fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
