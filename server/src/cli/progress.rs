//! The CLI's progress bar on stderr as a [`Task`], shared by every long subcommand.
//! indicatif hides it when stderr is not a terminal; then (a log file, CI, nohup) a
//! plain line goes to stderr every [`LOG_EVERY`] at most (none for runs shorter than
//! that), so long runs still show where they are. stdout (and so `--json` output) is never touched.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use capgrasp_models::task::Task;
use indicatif::{ProgressBar, ProgressStyle};

/// Least time between two progress lines when stderr is not a terminal.
const LOG_EVERY: Duration = Duration::from_secs(30);

/// Progress positions per unit of work; fractions are shown to 0.1 %.
const STEPS: u64 = 1000;

pub struct ProgressTask {
    bar: ProgressBar,
    /// Start and the last line written (or the start), when stderr is not a terminal.
    log: Option<Mutex<(Instant, Instant)>>,
}

impl ProgressTask {
    pub fn new() -> Self {
        let bar = ProgressBar::new(STEPS);
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        let log = (!std::io::stderr().is_terminal()).then(|| {
            let now = Instant::now();
            Mutex::new((now, now))
        });
        Self { bar, log }
    }

    /// Clear the bar once the work is done, before printing the report.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Task for ProgressTask {
    fn progress(&self, fraction: f64, message: &str) {
        self.bar
            .set_position((fraction.clamp(0.0, 1.0) * STEPS as f64).round() as u64);
        self.bar.set_message(message.to_string());
        if let Some(log) = &self.log
            && let Ok(mut state) = log.lock()
        {
            let now = Instant::now();
            if now - state.1 >= LOG_EVERY {
                state.1 = now;
                let secs = (now - state.0).as_secs();
                eprintln!(
                    "[{:02}:{:02}:{:02}] {:5.1}% {message}",
                    secs / 3600,
                    secs / 60 % 60,
                    secs % 60,
                    100.0 * fraction.clamp(0.0, 1.0)
                );
            }
        }
    }

    fn is_cancelled(&self) -> bool {
        false
    }
}
