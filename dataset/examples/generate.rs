//! Generates a dataset from a recipe without building the server:
//! `cargo run --release -p capgrasp-dataset --example generate -- OUT [RECIPE.json]`
//! (no recipe: the default recipe of docs/datasets.md, procedural objects only).
//! Progress goes to stderr, the report to stdout.

use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

use capgrasp_dataset::{Recipe, generate};
use capgrasp_models::task::Task;

struct Log {
    start: Instant,
    last: Mutex<f64>,
}

impl Task for Log {
    fn progress(&self, fraction: f64, message: &str) {
        let t = self.start.elapsed().as_secs_f64();
        let mut last = self.last.lock().expect("lock");
        if t - *last >= 10.0 {
            *last = t;
            eprintln!("[{t:7.1} s] {:5.1}% {message}", 100.0 * fraction);
        }
    }
    fn is_cancelled(&self) -> bool {
        false
    }
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let Some(out) = args.get(1) else {
        eprintln!("usage: generate OUT [RECIPE.json]");
        return std::process::ExitCode::from(2);
    };
    let recipe = match args.get(2) {
        Some(p) => match std::fs::read_to_string(p)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str::<Recipe>(&t).map_err(|e| e.to_string()))
        {
            Ok(r) => r,
            Err(e) => {
                eprintln!("error: recipe {p}: {e}");
                return std::process::ExitCode::from(2);
            }
        },
        None => Recipe::default_recipe(),
    };
    let task = Log {
        start: Instant::now(),
        last: Mutex::new(-10.0),
    };
    match generate(&recipe, Path::new(out), &task) {
        Ok(r) => {
            println!(
                "{}",
                serde_json::to_string_pretty(&r).expect("report serialises")
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(if e.is_bad_input() { 2 } else { 1 })
        }
    }
}
