//! Queue overhead: no-op jobs per second through claim / run / commit with 1 and 4
//! workers, and the latency from enqueue to start on an idle pool.
//!
//! `cargo run --release -p capgrasp-jobs --example queue_bench [-- JOBS]` (default 2000).
//! Uses a temporary database file (WAL, synchronous=NORMAL, as in production).

use std::time::{Duration, Instant};

use capgrasp_jobs::{
    JobStatus, NewJob, Queue, QueueConfig, WorkerConfig, WorkerPool, standard_registry,
};
use serde_json::json;

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let jobs: usize = match std::env::args().nth(1) {
        Some(n) => n
            .parse()
            .map_err(|_| format!("JOBS must be a number, got '{n}'"))?,
        None => 2000,
    };
    let dir = tempfile::tempdir()?;
    println!(
        "queue_bench: {jobs} no-op jobs per run, database in {}",
        dir.path().display()
    );
    for workers in [1usize, 4] {
        let url = format!(
            "sqlite://{}",
            dir.path().join(format!("drain-{workers}.db")).display()
        );
        let queue = Queue::connect(&url, standard_registry(), QueueConfig::default()).await?;
        let start = Instant::now();
        for _ in 0..jobs {
            queue.enqueue(NewJob::new("noop", json!({}))).await?;
        }
        let enqueue = start.elapsed();
        let start = Instant::now();
        let pool = WorkerPool::start(
            queue.clone(),
            WorkerConfig {
                concurrency: workers,
                ..WorkerConfig::default()
            },
        )?;
        wait_until_done(&queue, jobs).await?;
        let drain = start.elapsed();
        let stats = pool.shutdown(Duration::from_secs(5)).await;
        assert_eq!(
            stats.succeeded as usize, jobs,
            "every job must succeed: {stats:?}"
        );
        println!(
            "workers={workers}: {:.0} jobs/s ({jobs} jobs in {:.2} s); enqueue {:.0} jobs/s",
            jobs as f64 / drain.as_secs_f64(),
            drain.as_secs_f64(),
            jobs as f64 / enqueue.as_secs_f64()
        );
    }

    // Latency on an idle pool: enqueue one job, wait for it to start, repeat.
    let url = format!("sqlite://{}", dir.path().join("latency.db").display());
    let queue = Queue::connect(&url, standard_registry(), QueueConfig::default()).await?;
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 4,
            ..WorkerConfig::default()
        },
    )?;
    let mut events = queue.subscribe().await?;
    let mut latencies = Vec::new();
    let mut ids = Vec::new();
    for _ in 0..200 {
        tokio::time::sleep(Duration::from_millis(5)).await;
        let sent = Instant::now();
        let job = queue.enqueue(NewJob::new("noop", json!({}))).await?;
        ids.push(job.id);
        loop {
            let event = events.recv().await?;
            if event.job_id == job.id && event.kind == "running" {
                latencies.push(sent.elapsed());
                break;
            }
        }
    }
    pool.shutdown(Duration::from_secs(5)).await;
    let mut stamped = Vec::new();
    for id in ids {
        let job = queue.get(id).await?;
        if let Some(started) = job.started_at {
            stamped.push((started - job.created_at).num_milliseconds());
        }
    }
    stamped.sort();
    latencies.sort();
    let pct =
        |p: f64| latencies[((latencies.len() - 1) as f64 * p).round() as usize].as_secs_f64() * 1e3;
    println!(
        "enqueue -> start (in-process, idle pool, {} samples): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        latencies.len(),
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
    println!(
        "  from the stored timestamps (ms resolution): p50 {} ms, p99 {} ms",
        stamped[stamped.len() / 2],
        stamped[(stamped.len() - 1) * 99 / 100]
    );
    println!(
        "  (a worker in another process notices new work within its poll interval, 250 ms by default)"
    );
    Ok(())
}

async fn wait_until_done(queue: &Queue, jobs: usize) -> Result<(), Box<dyn std::error::Error>> {
    loop {
        let counts = queue.counts().await?;
        let done: u64 = counts
            .iter()
            .filter(|(s, _)| *s == JobStatus::Succeeded)
            .map(|(_, n)| n)
            .sum();
        if done as usize >= jobs {
            return Ok(());
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}
