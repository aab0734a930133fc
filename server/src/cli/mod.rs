//! Command-line front end. Every subcommand prints human output by default and one JSON
//! object on stdout with `--json`; errors go to stderr, exit code 2 for bad input, 1 for
//! failures that are not the user's fault.
//!
//! Each subcommand lives in its own module with an `Args` struct and a `run` function
//! that calls library code; nothing here computes anything itself.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
mod dataset;
mod evaluate;
mod inspect;
mod progress;
mod sample;
mod serve;
mod token;
mod train;
mod worker;

#[derive(Parser, Debug)]
#[command(
    name = "capgrasp",
    version,
    about = "Approach-constrained 6-DoF grasp sampling (CAPGrasp) as a service"
)]
pub struct Cli {
    /// Print one JSON object on stdout instead of human output.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run the paper's simulation benchmark on a dataset's held-out objects.
    Bench(bench::Args),
    /// Read a scan or mesh and print what was found.
    Inspect(inspect::Args),
    /// Generate, summarise or import labelled grasp datasets.
    Dataset(dataset::Args),
    /// Evaluate grasps on an object in simulation (analytic and/or physics stage).
    Evaluate(evaluate::Args),
    /// Run the web service (REST API, frontend, job workers).
    Serve(serve::Args),
    /// Sample approach-constrained grasps with CAPGrasp.
    Sample(sample::Args),
    /// Train the CAPGrasp sampler or discriminator on a dataset.
    Train(train::Args),
    /// Manage API tokens.
    Token(token::Args),
    /// Run job workers on the server's database (more capacity beside `serve`).
    Worker(worker::Args),
}

/// What a subcommand produced: a human rendering and a JSON rendering of the same facts.
pub struct Report {
    pub human: String,
    pub json: serde_json::Value,
}

#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The user's input is wrong (file, flag value): exit code 2.
    #[error("{0}")]
    BadInput(String),
    /// Something failed that is not the user's fault: exit code 1.
    #[error("{0:#}")]
    Failed(#[from] anyhow::Error),
}

impl CliError {
    pub fn bad_input(e: impl std::fmt::Display) -> Self {
        Self::BadInput(e.to_string())
    }

    fn exit_code(&self) -> u8 {
        match self {
            Self::BadInput(_) => 2,
            Self::Failed(_) => 1,
        }
    }
}

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout (exit 0) and usage errors to stderr (exit 2).
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let json = cli.json;
    let result = match cli.command {
        Command::Bench(args) => bench::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Dataset(args) => dataset::run(args),
        Command::Evaluate(args) => evaluate::run(args),
        Command::Serve(args) => serve::run(args),
        Command::Sample(args) => sample::run(args),
        Command::Train(args) => train::run(args),
        Command::Token(args) => token::run(args),
        Command::Worker(args) => worker::run(args),
    };
    match result {
        Ok(report) => {
            if json {
                println!("{}", report.json);
            } else {
                println!("{}", report.human.trim_end());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            if json {
                let kind = if e.exit_code() == 2 {
                    "bad_input"
                } else {
                    "failed"
                };
                eprintln!(
                    "{}",
                    serde_json::json!({"error": kind, "message": e.to_string()})
                );
            } else {
                eprintln!("error: {e}");
            }
            ExitCode::from(e.exit_code())
        }
    }
}
