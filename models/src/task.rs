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
        if self.is_cancelled() {
            Err(Cancelled)
        } else {
            Ok(())
        }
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

/// A stage of a larger computation: maps its progress `[0, 1]` into `[from, to]` of the
/// parent's and forwards cancellation.
pub struct Subtask<'a> {
    parent: &'a dyn Task,
    from: f64,
    to: f64,
}

impl<'a> Subtask<'a> {
    pub fn new(parent: &'a dyn Task, from: f64, to: f64) -> Self {
        Self { parent, from, to }
    }
}

impl Task for Subtask<'_> {
    fn progress(&self, fraction: f64, message: &str) {
        let f = self.from + (self.to - self.from) * fraction.clamp(0.0, 1.0);
        self.parent.progress(f, message);
    }

    fn is_cancelled(&self) -> bool {
        self.parent.is_cancelled()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    struct Recorder(Mutex<Vec<f64>>);

    impl Task for Recorder {
        fn progress(&self, fraction: f64, _message: &str) {
            self.0.lock().unwrap().push(fraction);
        }
        fn is_cancelled(&self) -> bool {
            false
        }
    }

    #[test]
    fn subtask_maps_progress_into_its_range() {
        let parent = Recorder(Mutex::new(Vec::new()));
        let sub = Subtask::new(&parent, 0.5, 0.7);
        sub.progress(0.0, "");
        sub.progress(0.5, "");
        sub.progress(2.0, "");
        let got = parent.0.lock().unwrap().clone();
        assert!(
            (got[0] - 0.5).abs() < 1e-12
                && (got[1] - 0.6).abs() < 1e-12
                && (got[2] - 0.7).abs() < 1e-12
        );
    }

    #[test]
    fn cancel_flag_stops_checkpoints() {
        let flag = CancelFlag::default();
        assert!(flag.checkpoint(0.1, "").is_ok());
        flag.cancel();
        assert_eq!(
            Subtask::new(&flag, 0.0, 1.0).checkpoint(0.2, ""),
            Err(Cancelled)
        );
    }
}
