//! Old job events are pruned: jobs finished longer ago than the retention keep only
//! their terminal event; recent, running and queued jobs keep everything.

mod common;

use std::time::Duration;

use serde_json::json;

use capgrasp_jobs::{JobId, JobStatus, NewJob, Queue, QueueConfig, WorkerConfig, WorkerPool};
use common::*;

const DAY_MS: i64 = 24 * 3600 * 1000;

async fn event_kinds(queue: &Queue, id: JobId) -> Vec<String> {
    queue
        .events_after(id, None, 1000)
        .await
        .unwrap()
        .into_iter()
        .map(|e| e.kind)
        .collect()
}

/// Pretend the job finished `days` ago.
async fn age(queue: &Queue, id: JobId, days: i64) {
    sqlx::query("UPDATE jobs SET finished_at = finished_at - ?1 WHERE id = ?2")
        .bind(days * DAY_MS)
        .bind(id.to_string())
        .execute(queue.pool())
        .await
        .unwrap();
}

async fn run_jobs(queue: &Queue, jobs: Vec<NewJob>) -> Vec<JobId> {
    let mut ids = Vec::new();
    for job in jobs {
        ids.push(queue.enqueue(job).await.unwrap().id);
    }
    ids
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_of_long_finished_jobs_are_pruned_but_the_terminal_one() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let pool = WorkerPool::start(queue.clone(), WorkerConfig::default()).unwrap();
    // A succeeded job with progress events, a dead one, and a recent one.
    let ids = run_jobs(
        &queue,
        vec![
            NewJob::new("sleep", json!({"ms": 600})),
            NewJob::new("sleep", json!({"ms": 1, "fail_attempts": 1})).max_attempts(1),
            NewJob::new("noop", json!({})),
        ],
    )
    .await;
    for &id in &ids {
        wait_terminal(&queue, id, Duration::from_secs(30)).await;
    }
    pool.shutdown(Duration::from_secs(5)).await;
    let (old_ok, old_failed, recent) = (ids[0], ids[1], ids[2]);
    let before = event_kinds(&queue, old_ok).await;
    assert!(before.len() >= 4, "{before:?}");
    assert!(before.iter().any(|k| k == "progress"), "{before:?}");
    let recent_before = event_kinds(&queue, recent).await;
    let dead_before = event_kinds(&queue, old_failed).await;

    // A queued job is never touched, whatever its age.
    let queued = queue
        .enqueue(NewJob::new("noop", json!({})))
        .await
        .unwrap()
        .id;
    age(&queue, old_ok, 31).await;
    age(&queue, old_failed, 45).await;
    age(&queue, recent, 29).await;

    let deleted = queue.prune_events().await.unwrap();
    assert_eq!(deleted as usize, before.len() - 1 + dead_before.len() - 1);
    assert_eq!(event_kinds(&queue, old_ok).await, ["succeeded"]);
    assert_eq!(event_kinds(&queue, old_failed).await, ["dead"]);
    assert_eq!(event_kinds(&queue, recent).await, recent_before);
    assert_eq!(event_kinds(&queue, queued).await, ["queued"]);
    // The job rows themselves stay, with their results and errors.
    let ok = queue.get(old_ok).await.unwrap();
    assert_eq!(ok.status, JobStatus::Succeeded);
    assert!(ok.result.is_some());
    let failed = queue.get(old_failed).await.unwrap();
    assert_eq!(failed.status, JobStatus::Dead);
    assert_eq!(failed.errors.len(), 1);
    // Idempotent.
    assert_eq!(queue.prune_events().await.unwrap(), 0);

    // Retention off: nothing is deleted.
    let keep_all = Queue::new(
        queue.pool().clone(),
        capgrasp_jobs::standard_registry(),
        QueueConfig {
            event_retention: None,
            ..QueueConfig::default()
        },
    );
    age(&queue, recent, 10).await;
    assert_eq!(keep_all.prune_events().await.unwrap(), 0);
    assert_eq!(event_kinds(&queue, recent).await, recent_before);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_worker_pool_prunes_periodically() {
    let (_dir, url) = temp_db();
    let queue = Queue::connect(
        &url,
        capgrasp_jobs::standard_registry(),
        QueueConfig {
            event_retention: Some(Duration::from_secs(3600)),
            event_prune_interval: Duration::from_millis(50),
            ..fast_config()
        },
    )
    .await
    .unwrap();
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 1,
            poll_interval: Duration::from_millis(20),
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let id = queue
        .enqueue(NewJob::new("sleep", json!({"ms": 300})))
        .await
        .unwrap()
        .id;
    wait_terminal(&queue, id, Duration::from_secs(30)).await;
    assert!(event_kinds(&queue, id).await.len() >= 3);
    age(&queue, id, 1).await;
    let start = std::time::Instant::now();
    while event_kinds(&queue, id).await.len() > 1 {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "the pool did not prune"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(event_kinds(&queue, id).await, ["succeeded"]);
    pool.shutdown(Duration::from_secs(5)).await;
}
