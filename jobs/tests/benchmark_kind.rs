//! The `benchmark` kind end to end on a tiny dataset generated here: the job runs the
//! benchmark runner, keeps its results in `<data_dir>/benchmarks/<job id>/`, and
//! registers the run in the dashboards' tables with the runner's own aggregate; a
//! cancelled job registers nothing and keeps its finished units.

mod common;

use std::path::Path;
use std::time::Duration;

use serde_json::{Value, json};

use capgrasp_dataset::{ObjectSource, Recipe};
use capgrasp_jobs::{
    JobError, JobStatus, NewJob, Queue, WorkerConfig, WorkerPool, product_registry_with,
};
use capgrasp_methods::benchmark::{ResultsDir, aggregate};
use capgrasp_models::task::Silent;
use capgrasp_store::{BlobStore, dashboards, projects, users};
use common::*;

/// Two held-out procedural objects, few grasps, one small view.
fn tiny_dataset(data_dir: &Path, project: i64) {
    let mut r = Recipe {
        seed: 3,
        train: vec![],
        held_out: vec![ObjectSource::Procedural { count: 2 }],
        grasps_per_object: 48,
        views_per_object: 1,
        physics_fraction: 0.0,
        ..Recipe::default()
    };
    r.camera.points = 256;
    let dir = data_dir.join(format!("projects/{project}/datasets/tiny"));
    capgrasp_dataset::generate(&r, &dir, &Silent).unwrap();
}

struct World {
    dir: tempfile::TempDir,
    queue: Queue,
    project_id: i64,
    user_id: i64,
}

async fn world() -> World {
    let (dir, url) = temp_db();
    let blobs = BlobStore::open(dir.path().join("blobs")).unwrap();
    let queue = Queue::connect(&url, product_registry_with(blobs, None), fast_config())
        .await
        .unwrap();
    let db = queue.pool();
    let user = users::create_user(db, "bencher", None, false)
        .await
        .unwrap();
    let project = projects::create_project(db, "bench", "", user.id)
        .await
        .unwrap();
    // The project's datasets live in its own folder of the data folder.
    tiny_dataset(dir.path(), project.id);
    World {
        dir,
        queue,
        project_id: project.id,
        user_id: user.id,
    }
}

async fn enqueue(w: &World, payload: Value) -> Result<capgrasp_jobs::JobRecord, JobError> {
    w.queue
        .enqueue(
            NewJob::new("benchmark", payload)
                .project(w.project_id.to_string())
                .created_by(w.user_id.to_string()),
        )
        .await
}

fn pool(w: &World) -> WorkerPool {
    WorkerPool::start(
        w.queue.clone(),
        WorkerConfig {
            concurrency: 1,
            ..WorkerConfig::default()
        },
    )
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_benchmark_job_registers_the_runners_aggregate() {
    let w = world().await;
    let workers = pool(&w);
    let job = enqueue(
        &w,
        json!({
            "dataset": "tiny",
            "methods": ["antipodal"],
            "alphas": [45.0, 90.0],
            "grasps_per_sector": 3,
            "cloud": "surface",
            "stage": "analytic",
            "seed": 1,
            "name": "tiny run"
        }),
    )
    .await
    .unwrap();
    let done = wait_terminal(&w.queue, job.id, Duration::from_secs(120)).await;
    workers.shutdown(Duration::from_secs(5)).await;
    assert_eq!(done.status, JobStatus::Succeeded, "{done:#?}");
    let result = done.result.unwrap();
    let run_id = result["benchmark_run_id"].as_i64().expect("registered");
    assert_eq!(result["units_total"], 2 * 2 * 32);
    assert_eq!(result["units_run"], 2 * 2 * 32);

    let db = w.queue.pool();
    let run = dashboards::get_benchmark_run(db, run_id).await.unwrap();
    assert_eq!(run.job_id.as_deref(), Some(job.id.to_string().as_str()));
    assert_eq!(run.project_id, w.project_id);
    assert_eq!(run.name, "tiny run");
    assert_eq!(run.created_by, Some(w.user_id));
    assert!(!run.partial);
    assert_eq!(run.config["dataset"], "tiny");
    assert_eq!(run.objects, 2);

    // The runner's own aggregate over the job's results folder.
    let folder = w.dir.path().join("benchmarks").join(job.id.to_string());
    let fingerprint: Value =
        serde_json::from_slice(&std::fs::read(folder.join("run.json")).unwrap()).unwrap();
    assert_eq!(fingerprint["grasps_per_sector"], 3);
    assert_eq!(fingerprint["eval"]["stage"], "analytic");
    let results = ResultsDir::open(&folder, &fingerprint).expect("the job's results folder");
    let mut records = Vec::new();
    for file in std::fs::read_dir(folder.join("objects")).unwrap() {
        let name = file.unwrap().file_name().into_string().unwrap();
        if let Some(object) = name.strip_suffix(".jsonl") {
            records.extend(results.read_object(object).unwrap());
        }
    }
    let (methods, alphas) = (vec!["antipodal".to_string()], vec![45.0, 90.0]);
    assert_eq!(records.len(), 2 * 2 * 32);
    let summary = aggregate(&records, &methods, &alphas);
    let stored = dashboards::benchmark_metrics(db, run_id, None, None)
        .await
        .unwrap();
    let expected: Vec<_> = summary.table.iter().filter(|r| r.auc.is_some()).collect();
    assert!(!expected.is_empty(), "no ground truth in any sector");
    assert_eq!(stored.len(), expected.len());
    for row in expected {
        let s = stored
            .iter()
            .find(|m| m.method == row.method && m.alpha_deg == row.alpha_deg)
            .unwrap();
        assert_eq!(Some(s.auc), row.auc, "AUC at alpha {}", row.alpha_deg);
        assert_eq!(Some(s.success_rate), row.success_rate);
        assert_eq!(Some(s.kept_ratio), row.kept_ratio);
        assert_eq!(s.grasps as usize, row.grasps);
    }
    let sectors = dashboards::benchmark_results(db, run_id).await.unwrap();
    assert_eq!(sectors.len(), records.len());
    let total: i64 = sectors.iter().map(|r| r.successes).sum();
    assert_eq!(
        total as usize,
        records.iter().map(|r| r.successes).sum::<usize>()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_benchmark_registers_nothing_and_keeps_its_units() {
    let w = world().await;
    let workers = pool(&w);
    // Long enough (physics, many units) to be cancelled part way.
    let job = enqueue(
        &w,
        json!({"dataset": "tiny", "methods": ["antipodal"], "grasps_per_sector": 20,
               "cloud": "surface", "seed": 2}),
    )
    .await
    .unwrap();
    wait_for(&w.queue, job.id, Duration::from_secs(120), |j| {
        j.status == JobStatus::Running && j.progress > 0.0
    })
    .await;
    w.queue.cancel(job.id).await.unwrap();
    let done = wait_terminal(&w.queue, job.id, Duration::from_secs(60)).await;
    workers.shutdown(Duration::from_secs(5)).await;
    assert_eq!(done.status, JobStatus::Cancelled, "{done:#?}");
    assert!(done.result.is_none());
    let runs = dashboards::benchmark_runs_of_job(w.queue.pool(), &job.id.to_string())
        .await
        .unwrap();
    assert!(runs.is_empty(), "a cancelled run was registered");
    let objects = w
        .dir
        .path()
        .join("benchmarks")
        .join(job.id.to_string())
        .join("objects");
    let lines: usize = std::fs::read_dir(&objects)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .map(|p| std::fs::read_to_string(p).unwrap().lines().count())
        .sum();
    assert!(lines >= 1, "the finished units were not kept for a resume");
    assert!(lines < 2 * 5 * 32, "the run was not cancelled part way");
}

#[tokio::test]
async fn bad_payloads_are_refused_at_enqueue() {
    let w = world().await;
    let refused = |e: Result<_, JobError>| match e {
        Err(JobError::InvalidPayload { message, .. }) => message,
        other => panic!("accepted: {other:?}"),
    };
    let m = refused(enqueue(&w, json!({"dataset": "missing"})).await);
    assert!(m.contains("unknown dataset") && m.contains("tiny"), "{m}");
    let m = refused(enqueue(&w, json!({"dataset": "../tiny"})).await);
    assert!(m.contains("not a dataset name"), "{m}");
    let m = refused(enqueue(&w, json!({"dataset": "tiny", "methods": ["nope"]})).await);
    assert!(m.contains("available: antipodal"), "{m}");
    let m = refused(enqueue(&w, json!({"dataset": "tiny", "alphas": [0.0]})).await);
    assert!(m.contains("alpha"), "{m}");
    let m = refused(enqueue(&w, json!({"dataset": "tiny", "grasps_per_sector": 0})).await);
    assert!(m.contains("grasps per sector"), "{m}");
}
