//! A worker process for the crash tests: the standard kinds plus `record-effect`, with a
//! lease length set on the command line so a SIGKILLed worker's jobs come back quickly.
//!
//! `jobs-test-worker --database URL [--concurrency N] [--lease-ms MS]`; prints
//! `ready <worker-id>` once it is claiming. Not part of the product (the product's worker
//! is `capgrasp worker`).

use std::process::ExitCode;
use std::time::Duration;

use capgrasp_jobs::testkit::{RecordEffect, create_effects_table};
use capgrasp_jobs::{Queue, QueueConfig, WorkerConfig, WorkerPool, standard_registry};

fn main() -> ExitCode {
    let mut database = None;
    let mut concurrency = 2usize;
    let mut lease_ms = 1000u64;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args.next();
        match (flag.as_str(), value) {
            ("--database", Some(v)) => database = Some(v),
            ("--concurrency", Some(v)) => concurrency = v.parse().unwrap_or(0),
            ("--lease-ms", Some(v)) => lease_ms = v.parse().unwrap_or(0),
            _ => {
                eprintln!(
                    "usage: jobs-test-worker --database URL [--concurrency N] [--lease-ms MS]"
                );
                return ExitCode::from(2);
            }
        }
    }
    let Some(database) = database else {
        eprintln!("--database is required");
        return ExitCode::from(2);
    };
    if concurrency == 0 || lease_ms < 100 {
        eprintln!("--concurrency must be >= 1 and --lease-ms >= 100");
        return ExitCode::from(2);
    }
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(runtime) => runtime,
        Err(e) => {
            eprintln!("starting the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result: Result<(), String> = runtime.block_on(async {
        let config = QueueConfig {
            lease: Duration::from_millis(lease_ms),
            heartbeat_interval: Duration::from_millis(lease_ms / 4),
            backoff_base: Duration::from_millis(50),
            backoff_max: Duration::from_millis(500),
            ..QueueConfig::default()
        };
        let queue = Queue::connect(&database, standard_registry().with(RecordEffect), config)
            .await
            .map_err(|e| e.to_string())?;
        create_effects_table(queue.pool())
            .await
            .map_err(|e| e.to_string())?;
        let pool = WorkerPool::start(
            queue,
            WorkerConfig {
                concurrency,
                poll_interval: Duration::from_millis(50),
                reap_interval: Duration::from_millis(100),
                ..WorkerConfig::default()
            },
        )
        .map_err(|e| e.to_string())?;
        println!("ready {}", pool.worker_id());
        tokio::signal::ctrl_c().await.map_err(|e| e.to_string())?;
        pool.shutdown(Duration::from_secs(5)).await;
        Ok(())
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
