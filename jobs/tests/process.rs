//! Crash tests with real worker processes (the `jobs-test-worker` binary) killed with
//! SIGKILL while they hold jobs.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serde_json::json;

use capgrasp_jobs::testkit::{RecordEffect, create_effects_table};
use capgrasp_jobs::{JobStatus, NewJob, Queue, standard_registry};
use common::*;

struct Worker {
    child: Child,
    id: String,
}

impl Worker {
    fn spawn(url: &str) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_jobs-test-worker"))
            .args(["--database", url, "--concurrency", "2", "--lease-ms", "600"])
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn worker");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .expect("read ready line");
        let id = line
            .trim()
            .strip_prefix("ready ")
            .expect("worker says ready")
            .to_owned();
        Self { child, id }
    }

    /// SIGKILL: no shutdown code runs, leases are simply abandoned.
    fn kill(mut self) {
        self.child.kill().expect("SIGKILL");
        let status = self.child.wait().expect("reap");
        assert_eq!(
            std::os::unix::process::ExitStatusExt::signal(&status),
            Some(9),
            "killed by SIGKILL"
        );
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn producer(url: &str) -> Queue {
    let queue = queue(url, standard_registry().with(RecordEffect)).await;
    create_effects_table(queue.pool()).await.unwrap();
    queue
}

async fn effects_of(queue: &Queue, job: &str) -> Vec<(i64, bool)> {
    sqlx::query_as("SELECT attempt, partial FROM job_effects WHERE job_id = ?1")
        .bind(job)
        .fetch_all(queue.pool())
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_whose_worker_is_sigkilled_is_retried_and_stored_once() {
    let (_dir, url) = temp_db();
    let queue = producer(&url).await;
    let first = Worker::spawn(&url);
    let job = queue
        .enqueue(NewJob::new("record-effect", json!({ "ms": 1500 })))
        .await
        .unwrap();
    let running = wait_for(&queue, job.id, Duration::from_secs(10), |j| {
        j.status == JobStatus::Running && j.progress > 0.0
    })
    .await;
    let first_id = first.id.clone();
    assert_eq!(running.lease_owner.as_deref(), Some(first_id.as_str()));
    first.kill();

    let second = Worker::spawn(&url);
    let done = wait_terminal(&queue, job.id, Duration::from_secs(20)).await;
    assert_eq!(done.status, JobStatus::Succeeded, "{done:#?}");
    assert_eq!(done.attempts, 2);
    assert_eq!(done.errors.len(), 1);
    assert!(
        done.errors[0].message.contains(&first_id) && done.errors[0].message.contains("lease"),
        "{:?}",
        done.errors
    );
    assert_eq!(
        effects_of(&queue, &job.id.to_string()).await,
        vec![(2, false)],
        "results stored exactly once"
    );
    drop(second);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killing_and_restarting_workers_with_jobs_queued_and_running_loses_nothing() {
    let (_dir, url) = temp_db();
    let queue = producer(&url).await;
    let mut ids = Vec::new();
    for _ in 0..12 {
        ids.push(
            queue
                .enqueue(NewJob::new("record-effect", json!({ "ms": 250 })))
                .await
                .unwrap()
                .id,
        );
    }
    let first = Worker::spawn(&url);
    // Kill it while it holds jobs and others wait.
    loop {
        let counts = queue.counts().await.unwrap();
        let of = |s| {
            counts
                .iter()
                .find(|(status, _)| *status == s)
                .map_or(0, |(_, n)| *n)
        };
        if of(JobStatus::Succeeded) >= 2 && of(JobStatus::Running) >= 1 {
            assert!(of(JobStatus::Queued) >= 1);
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    first.kill();

    let second = Worker::spawn(&url);
    let third = Worker::spawn(&url);
    wait_all_terminal(&queue, Duration::from_secs(60)).await;
    assert_eq!(
        queue.counts().await.unwrap(),
        vec![(JobStatus::Succeeded, 12)]
    );
    for id in &ids {
        let effects = effects_of(&queue, &id.to_string()).await;
        let job = queue.get(*id).await.unwrap();
        assert_eq!(effects.len(), 1, "job {id}: {effects:?}");
        assert_eq!(
            effects[0].0,
            i64::from(job.attempts),
            "the effect comes from the attempt that succeeded"
        );
    }
    let retried: i64 = sqlx::query_scalar("SELECT count(*) FROM jobs WHERE attempts > 1")
        .fetch_one(queue.pool())
        .await
        .unwrap();
    assert!(retried >= 1, "the killed worker's jobs were retried");
    drop((second, third));
}
