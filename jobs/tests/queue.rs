//! The queue's guarantees, on real SQLite files with in-process worker pools.

mod common;

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::Deserialize;
use serde_json::{Value, json};

use capgrasp_jobs::{
    CommitContext, JobContext, JobError, JobFailure, JobFilter, JobKind, JobStatus, NewJob,
    WorkerConfig, WorkerPool, standard_registry,
};
use capgrasp_models::task::Task;
use common::*;

/// Counts runs per job in memory and writes one row per success in the commit step.
#[derive(Clone, Default)]
struct Counted {
    runs: Arc<Mutex<HashMap<u64, usize>>>,
    running: Arc<AtomicUsize>,
    max_running: Arc<AtomicUsize>,
    limit: Option<u32>,
    work: Duration,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CountedPayload {
    n: u64,
}

impl JobKind for Counted {
    type Payload = CountedPayload;
    type Output = u64;

    fn name(&self) -> &'static str {
        "counted"
    }

    fn concurrency_limit(&self) -> Option<u32> {
        self.limit
    }

    fn run(&self, payload: CountedPayload, ctx: &JobContext) -> Result<u64, JobFailure> {
        let now = self.running.fetch_add(1, Ordering::SeqCst) + 1;
        self.max_running.fetch_max(now, Ordering::SeqCst);
        *self.runs.lock().unwrap().entry(payload.n).or_default() += 1;
        std::thread::sleep(self.work);
        self.running.fetch_sub(1, Ordering::SeqCst);
        ctx.checkpoint(1.0, "done")?;
        Ok(payload.n)
    }

    async fn commit(&self, n: u64, cx: &mut CommitContext<'_>) -> Result<Value, JobFailure> {
        sqlx::query("INSERT INTO counted_results (job_id, n) VALUES (?1, ?2)")
            .bind(cx.job_id.to_string())
            .bind(n as i64)
            .execute(&mut *cx.conn)
            .await?;
        Ok(json!({ "n": n }))
    }
}

async fn create_results_table(queue: &capgrasp_jobs::Queue) {
    sqlx::query(
        "CREATE TABLE IF NOT EXISTS counted_results (job_id TEXT NOT NULL, n INTEGER NOT NULL)",
    )
    .execute(queue.pool())
    .await
    .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn thousand_jobs_on_four_workers_each_run_exactly_once() {
    let (_dir, url) = temp_db();
    let kind = Counted::default();
    let producer = queue(&url, standard_registry().with(kind.clone())).await;
    create_results_table(&producer).await;
    // Four independent pools with their own connections compete for the same rows.
    let mut pools = Vec::new();
    for _ in 0..4 {
        let q = queue(&url, standard_registry().with(kind.clone())).await;
        pools.push(
            WorkerPool::start(
                q,
                WorkerConfig {
                    concurrency: 1,
                    poll_interval: Duration::from_millis(20),
                    ..WorkerConfig::default()
                },
            )
            .unwrap(),
        );
    }
    for n in 0..1000u64 {
        producer
            .enqueue(NewJob::new("counted", json!({ "n": n })))
            .await
            .unwrap();
    }
    wait_all_terminal(&producer, Duration::from_secs(120)).await;

    let runs = kind.runs.lock().unwrap().clone();
    assert_eq!(runs.len(), 1000);
    assert!(
        runs.values().all(|&count| count == 1),
        "some job ran more than once"
    );
    let (rows, distinct): (i64, i64) =
        sqlx::query_as("SELECT count(*), count(DISTINCT job_id) FROM counted_results")
            .fetch_one(producer.pool())
            .await
            .unwrap();
    assert_eq!((rows, distinct), (1000, 1000));
    let counts = producer.counts().await.unwrap();
    assert_eq!(counts, vec![(JobStatus::Succeeded, 1000)]);
    let max_attempts: i64 = sqlx::query_scalar("SELECT max(attempts) FROM jobs")
        .fetch_one(producer.pool())
        .await
        .unwrap();
    assert_eq!(max_attempts, 1);
    let mut claimed = 0;
    for pool in pools {
        let stats = pool.shutdown(Duration::from_secs(5)).await;
        assert!(
            stats.claimed > 0,
            "every pool should have taken some jobs: {stats:?}"
        );
        claimed += stats.claimed;
    }
    assert_eq!(claimed, 1000);
}

#[tokio::test]
async fn invalid_payload_is_rejected_at_enqueue_and_nothing_is_stored() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let cases = [
        json!({ "ms": "ten" }),
        json!({ "ms": 10, "typo": 1 }),
        json!({}),
        json!([1, 2]),
        json!(null),
        json!({ "ms": 999_999_999 }),
    ];
    for payload in cases {
        let err = queue
            .enqueue(NewJob::new("sleep", payload.clone()))
            .await
            .unwrap_err();
        assert!(
            matches!(err, JobError::InvalidPayload { .. }),
            "{payload}: {err}"
        );
        assert!(err.is_client_error());
    }
    let err = queue
        .enqueue(NewJob::new("no-such-kind", json!({})))
        .await
        .unwrap_err();
    assert!(matches!(err, JobError::UnknownKind { .. }), "{err}");
    assert!(
        err.to_string().contains("sleep"),
        "message lists known kinds: {err}"
    );
    let err = queue
        .enqueue(NewJob::new("noop", json!({})).max_attempts(0))
        .await
        .unwrap_err();
    assert!(matches!(err, JobError::InvalidRequest(_)), "{err}");
    assert!(queue.counts().await.unwrap().is_empty());
}

#[tokio::test]
async fn idempotency_key_returns_the_first_job_and_rejects_a_different_body() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let first = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 5 })).idempotency_key("k1"))
        .await
        .unwrap();
    let again = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 5 })).idempotency_key("k1"))
        .await
        .unwrap();
    assert_eq!(first.id, again.id);
    let err = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 6 })).idempotency_key("k1"))
        .await
        .unwrap_err();
    assert!(
        matches!(err, JobError::IdempotencyConflict { existing, .. } if existing == first.id),
        "{err}"
    );
    let other = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 5 })).idempotency_key("k2"))
        .await
        .unwrap();
    assert_ne!(other.id, first.id);
    let unkeyed = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 5 })))
        .await
        .unwrap();
    let unkeyed2 = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 5 })))
        .await
        .unwrap();
    assert_ne!(unkeyed.id, unkeyed2.id);
    let total: i64 = sqlx::query_scalar("SELECT count(*) FROM jobs")
        .fetch_one(queue.pool())
        .await
        .unwrap();
    assert_eq!(total, 4);
    // The database itself enforces it, whatever the code path.
    let dup = sqlx::query("UPDATE jobs SET idempotency_key = 'k1' WHERE id = ?1")
        .bind(other.id.to_string())
        .execute(queue.pool())
        .await;
    assert!(dup.is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn retryable_failures_back_off_then_go_dead_with_every_error_kept() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 2,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let doomed = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 1, "fail_attempts": 10 })).max_attempts(3))
        .await
        .unwrap();
    let flaky = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 1, "fail_attempts": 1 })).max_attempts(3))
        .await
        .unwrap();

    let doomed = wait_terminal(&queue, doomed.id, Duration::from_secs(10)).await;
    assert_eq!(doomed.status, JobStatus::Dead);
    assert_eq!(doomed.attempts, 3);
    assert_eq!(doomed.errors.len(), 3);
    assert_eq!(
        doomed.errors.iter().map(|e| e.attempt).collect::<Vec<_>>(),
        vec![1, 2, 3]
    );
    assert!(
        doomed
            .last_error
            .as_deref()
            .unwrap()
            .contains("simulated failure on attempt 3")
    );
    assert!(doomed.finished_at.is_some());
    // Exponential backoff: the gap before attempt 3 is at least twice the base.
    let gap = doomed.errors[2].at - doomed.errors[1].at;
    assert!(
        gap >= chrono::Duration::milliseconds(100),
        "backoff too short: {gap}"
    );

    let flaky = wait_terminal(&queue, flaky.id, Duration::from_secs(10)).await;
    assert_eq!(flaky.status, JobStatus::Succeeded);
    assert_eq!(flaky.attempts, 2);
    assert_eq!(
        flaky.errors.len(),
        1,
        "the failed attempt's error is kept after success"
    );
    pool.shutdown(Duration::from_secs(2)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelling_a_long_job_stops_it_within_two_seconds() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 1,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let long = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 60_000 })))
        .await
        .unwrap();
    let waiting = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 60_000 })))
        .await
        .unwrap();
    wait_for(&queue, long.id, Duration::from_secs(5), |job| {
        job.status == JobStatus::Running && job.progress > 0.0
    })
    .await;

    // A queued job is cancelled without running.
    let cancelled = queue.cancel(waiting.id).await.unwrap();
    assert_eq!(cancelled.status, JobStatus::Cancelled);
    assert_eq!(cancelled.attempts, 0);

    let asked = Instant::now();
    let record = queue.cancel(long.id).await.unwrap();
    assert!(record.cancel_requested);
    let done = wait_terminal(&queue, long.id, Duration::from_secs(5)).await;
    let took = asked.elapsed();
    assert_eq!(done.status, JobStatus::Cancelled);
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert!(!done.result_partial && done.result.is_none());

    assert_eq!(
        queue.get(waiting.id).await.unwrap().attempts,
        0,
        "a cancelled queued job never runs"
    );
    // Cancelling a finished job changes nothing.
    assert_eq!(
        queue.cancel(long.id).await.unwrap().status,
        JobStatus::Cancelled
    );
    let missing = queue.cancel(uuid::Uuid::now_v7()).await.unwrap_err();
    assert!(matches!(missing, JobError::NotFound(_)));
    pool.shutdown(Duration::from_secs(2)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_are_pushed_live_persisted_throttled_and_resumable() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let mut live = queue.subscribe().await.unwrap();
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 1,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let job = queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 1500 })))
        .await
        .unwrap();

    let mut seen = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while seen
        .last()
        .is_none_or(|e: &capgrasp_jobs::JobEvent| e.kind != "succeeded")
    {
        let event = tokio::time::timeout_at(deadline.into(), live.recv())
            .await
            .expect("events in time")
            .unwrap();
        if event.job_id == job.id {
            seen.push(event);
        }
    }
    let kinds: Vec<&str> = seen.iter().map(|e| e.kind.as_str()).collect();
    assert_eq!(kinds.first(), Some(&"queued"));
    assert_eq!(kinds.get(1), Some(&"running"));
    let progress = kinds.iter().filter(|k| **k == "progress").count();
    // 1.5 s of work reporting every 20 ms: persisted about 4 times a second, not 75.
    assert!((2..=10).contains(&progress), "{progress} progress events");
    assert!(seen.windows(2).all(|w| w[0].id < w[1].id));
    assert_eq!(
        seen.last().unwrap().data["result"]["slept_ms"]
            .as_u64()
            .map(|ms| ms >= 1500),
        Some(true)
    );

    // Resume after the second event: exactly the rest, from the database.
    let stored = queue
        .events_after(job.id, Some(seen[1].id), 1000)
        .await
        .unwrap();
    assert_eq!(stored, seen[2..].to_vec());
    let all = queue.events_after(job.id, None, 1000).await.unwrap();
    assert_eq!(all, seen);
    pool.shutdown(Duration::from_secs(2)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn per_kind_concurrency_limit_holds_across_pools() {
    let (_dir, url) = temp_db();
    let kind = Counted {
        limit: Some(1),
        work: Duration::from_millis(60),
        ..Counted::default()
    };
    let a = queue(&url, standard_registry().with(kind.clone())).await;
    let b = queue(&url, standard_registry().with(kind.clone())).await;
    create_results_table(&a).await;
    let pools = [
        WorkerPool::start(
            a.clone(),
            WorkerConfig {
                concurrency: 3,
                poll_interval: Duration::from_millis(10),
                ..WorkerConfig::default()
            },
        )
        .unwrap(),
        WorkerPool::start(
            b,
            WorkerConfig {
                concurrency: 3,
                poll_interval: Duration::from_millis(10),
                ..WorkerConfig::default()
            },
        )
        .unwrap(),
    ];
    for n in 0..8 {
        a.enqueue(NewJob::new("counted", json!({ "n": n })))
            .await
            .unwrap();
    }
    // Unlimited kinds still run beside the limited one.
    for _ in 0..4 {
        a.enqueue(NewJob::new("sleep", json!({ "ms": 100 })))
            .await
            .unwrap();
    }
    wait_all_terminal(&a, Duration::from_secs(30)).await;
    assert_eq!(kind.max_running.load(Ordering::SeqCst), 1);
    assert_eq!(a.counts().await.unwrap(), vec![(JobStatus::Succeeded, 12)]);
    for pool in pools {
        pool.shutdown(Duration::from_secs(2)).await;
    }
}

#[tokio::test]
async fn list_filters_and_pages_newest_first() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let mut ids = Vec::new();
    for i in 0..7 {
        let project = if i % 2 == 0 { "p-even" } else { "p-odd" };
        ids.push(
            queue
                .enqueue(
                    NewJob::new("noop", json!({}))
                        .project(project)
                        .created_by("u1"),
                )
                .await
                .unwrap()
                .id,
        );
    }
    queue
        .enqueue(NewJob::new("sleep", json!({ "ms": 1 })))
        .await
        .unwrap();
    queue.cancel(ids[0]).await.unwrap();

    let mut filter = JobFilter {
        kind: Some("noop".into()),
        limit: Some(3),
        ..JobFilter::default()
    };
    let mut got = Vec::new();
    loop {
        let page = queue.list(&filter).await.unwrap();
        assert!(page.jobs.len() <= 3);
        got.extend(page.jobs.iter().map(|j| j.id));
        match page.next_cursor {
            Some(cursor) => filter.cursor = Some(cursor),
            None => break,
        }
    }
    let mut expected = ids.clone();
    expected.reverse();
    assert_eq!(got, expected);

    let even = queue
        .list(&JobFilter {
            project_id: Some("p-even".into()),
            ..JobFilter::default()
        })
        .await
        .unwrap();
    assert_eq!(even.jobs.len(), 4);
    let visible = queue
        .list(&JobFilter {
            project_ids: Some(vec!["p-odd".into(), "other".into()]),
            ..JobFilter::default()
        })
        .await
        .unwrap();
    assert_eq!(visible.jobs.len(), 3);
    let cancelled = queue
        .list(&JobFilter {
            status: Some(JobStatus::Cancelled),
            ..JobFilter::default()
        })
        .await
        .unwrap();
    assert_eq!(
        cancelled.jobs.iter().map(|j| j.id).collect::<Vec<_>>(),
        vec![ids[0]]
    );
    let bad = queue
        .list(&JobFilter {
            limit: Some(0),
            ..JobFilter::default()
        })
        .await
        .unwrap_err();
    assert!(matches!(bad, JobError::InvalidRequest(_)));
    assert!(matches!(
        queue.get(uuid::Uuid::now_v7()).await.unwrap_err(),
        JobError::NotFound(_)
    ));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_hands_unfinished_jobs_back_and_a_restart_finishes_them() {
    let (_dir, url) = temp_db();
    let queue = standard_queue(&url).await;
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 2,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let mut ids = Vec::new();
    for _ in 0..2 {
        ids.push(
            queue
                .enqueue(NewJob::new("sleep", json!({ "ms": 30_000 })))
                .await
                .unwrap()
                .id,
        );
    }
    let queued = queue
        .enqueue(NewJob::new("noop", json!({})).priority(-1))
        .await
        .unwrap();
    for id in &ids {
        wait_for(&queue, *id, Duration::from_secs(5), |job| {
            job.status == JobStatus::Running
        })
        .await;
    }
    let stats = pool.shutdown(Duration::from_millis(200)).await;
    assert_eq!(stats.released, 2);
    for id in &ids {
        let job = queue.get(*id).await.unwrap();
        assert_eq!(
            (job.status, job.attempts),
            (JobStatus::Queued, 0),
            "{job:#?}"
        );
    }
    drop(queue);

    // "Restart": a new queue and pool over the same file.
    let queue = standard_queue(&url).await;
    sqlx::query("UPDATE jobs SET payload = json_set(payload, '$.ms', 50) WHERE kind = 'sleep'")
        .execute(queue.pool())
        .await
        .unwrap();
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 2,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    wait_all_terminal(&queue, Duration::from_secs(10)).await;
    assert_eq!(
        queue.counts().await.unwrap(),
        vec![(JobStatus::Succeeded, 3)]
    );
    assert_eq!(queue.get(queued.id).await.unwrap().attempts, 1);
    pool.shutdown(Duration::from_secs(2)).await;
}

/// A kind that returns what it has when cancelled: committed as a partial result.
struct Partial;

impl JobKind for Partial {
    type Payload = Value;
    type Output = u32;

    fn name(&self) -> &'static str {
        "partial"
    }

    fn run(&self, _payload: Value, ctx: &JobContext) -> Result<u32, JobFailure> {
        let mut steps = 0;
        while !ctx.is_cancelled() && steps < 10_000 {
            steps += 1;
            ctx.progress(f64::from(steps) / 10_000.0, "stepping");
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(steps)
    }

    async fn commit(&self, steps: u32, cx: &mut CommitContext<'_>) -> Result<Value, JobFailure> {
        Ok(json!({ "steps": steps, "partial": cx.partial }))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_run_may_commit_a_result_marked_partial() {
    let (_dir, url) = temp_db();
    let queue = queue(&url, standard_registry().with(Partial)).await;
    let pool = WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 1,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let job = queue
        .enqueue(NewJob::new("partial", json!({})))
        .await
        .unwrap();
    wait_for(&queue, job.id, Duration::from_secs(5), |job| {
        job.progress > 0.0
    })
    .await;
    queue.cancel(job.id).await.unwrap();
    let done = wait_terminal(&queue, job.id, Duration::from_secs(5)).await;
    assert_eq!(done.status, JobStatus::Cancelled);
    assert!(done.result_partial);
    assert_eq!(done.result.as_ref().unwrap()["partial"], json!(true));
    assert!(done.result.unwrap()["steps"].as_u64().unwrap() < 10_000);
    pool.shutdown(Duration::from_secs(2)).await;
}

/// The SSE handler's pattern: subscribe, then write. An event committed right after
/// `subscribe` returns must reach the receiver even though the feed task has not yet
/// run (the feed used to pick its start cursor lazily and could skip it).
#[tokio::test]
async fn an_event_committed_right_after_subscribe_is_delivered() {
    for _ in 0..5 {
        let (_dir, url) = temp_db();
        let queue = standard_queue(&url).await;
        let mut live = queue.subscribe().await.unwrap();
        let job = queue
            .enqueue(NewJob::new("sleep", json!({ "ms": 5 })))
            .await
            .unwrap();
        let event = tokio::time::timeout(Duration::from_secs(5), live.recv())
            .await
            .expect("the queued event arrives")
            .unwrap();
        assert_eq!(event.job_id, job.id);
        assert_eq!(event.kind, "queued");
    }
}
