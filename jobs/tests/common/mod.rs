#![allow(dead_code)]

use std::time::{Duration, Instant};

use capgrasp_jobs::{JobId, JobRecord, JobStatus, Queue, QueueConfig, Registry, standard_registry};

/// A fresh database file in a temporary directory (kept alive by the returned guard).
pub fn temp_db() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().expect("temp dir");
    let url = format!("sqlite://{}", dir.path().join("jobs.db").display());
    (dir, url)
}

/// Short leases and backoff so failure paths run in test time.
pub fn fast_config() -> QueueConfig {
    QueueConfig {
        lease: Duration::from_millis(1000),
        heartbeat_interval: Duration::from_millis(250),
        backoff_base: Duration::from_millis(50),
        backoff_max: Duration::from_millis(400),
        ..QueueConfig::default()
    }
}

pub async fn queue(url: &str, registry: Registry) -> Queue {
    Queue::connect(url, registry, fast_config())
        .await
        .expect("open queue")
}

pub async fn standard_queue(url: &str) -> Queue {
    queue(url, standard_registry()).await
}

/// Poll until the job reaches `pred` or the timeout passes (then panic with its state).
pub async fn wait_for(
    queue: &Queue,
    id: JobId,
    timeout: Duration,
    pred: impl Fn(&JobRecord) -> bool,
) -> JobRecord {
    let start = Instant::now();
    loop {
        let job = queue.get(id).await.expect("get job");
        if pred(&job) {
            return job;
        }
        assert!(
            start.elapsed() < timeout,
            "job did not reach the expected state in {timeout:?}: {job:#?}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

pub async fn wait_terminal(queue: &Queue, id: JobId, timeout: Duration) -> JobRecord {
    wait_for(queue, id, timeout, |job| job.status.is_terminal()).await
}

pub async fn wait_all_terminal(queue: &Queue, timeout: Duration) {
    let start = Instant::now();
    loop {
        let counts = queue.counts().await.expect("counts");
        let open: u64 = counts
            .iter()
            .filter(|(status, _)| matches!(status, JobStatus::Queued | JobStatus::Running))
            .map(|(_, n)| n)
            .sum();
        if open == 0 {
            return;
        }
        assert!(
            start.elapsed() < timeout,
            "jobs still open after {timeout:?}: {counts:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
