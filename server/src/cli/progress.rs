//! The CLI's progress bar on stderr as a [`Task`], shared by every long subcommand.
//! indicatif hides it when stderr is not a terminal, so `--json` output stays clean.

use capgrasp_models::task::Task;
use indicatif::{ProgressBar, ProgressStyle};

/// Progress positions per unit of work; fractions are shown to 0.1 %.
const STEPS: u64 = 1000;

pub struct ProgressTask {
    bar: ProgressBar,
}

impl ProgressTask {
    pub fn new() -> Self {
        let bar = ProgressBar::new(STEPS);
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        Self { bar }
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
    }

    fn is_cancelled(&self) -> bool {
        false
    }
}
