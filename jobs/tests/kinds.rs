//! The product kinds end to end: an uploaded mesh object, `sample` (antipodal, in-cone)
//! storing a grasp set in its completion transaction, then `evaluate` over that set.

mod common;

use std::time::Duration;

use serde_json::json;

use capgrasp_jobs::{
    JobError, JobStatus, NewJob, Queue, WorkerConfig, WorkerPool, product_registry_with,
};
use capgrasp_store::objects::{BoundingBox, NewObject, insert_object};
use capgrasp_store::{BlobStore, constraints, grasp_sets, objects, projects, users};
use common::*;

/// A closed, outward-oriented box mesh (metres) as OBJ text.
fn box_obj(hx: f64, hy: f64, hz: f64) -> String {
    let mut s = String::new();
    for i in 0..8 {
        let x = if i & 1 == 0 { -hx } else { hx };
        let y = if i & 2 == 0 { -hy } else { hy };
        let z = if i & 4 == 0 { -hz } else { hz };
        s.push_str(&format!("v {x} {y} {z}\n"));
    }
    // Counter-clockwise seen from outside.
    let faces = [
        [1, 3, 4, 2], // -z (1-based corner ids: bit 0 of id-1 is x, bit 1 y, bit 2 z)
        [5, 6, 8, 7], // +z
        [1, 2, 6, 5], // -y
        [3, 7, 8, 4], // +y
        [1, 5, 7, 3], // -x
        [2, 4, 8, 6], // +x
    ];
    for [a, b, c, d] in faces {
        s.push_str(&format!("f {a} {b} {c}\nf {a} {c} {d}\n"));
    }
    s
}

struct World {
    _dir: tempfile::TempDir,
    queue: Queue,
    project_id: i64,
    user_id: i64,
    object_id: i64,
}

async fn world() -> World {
    let (dir, url) = temp_db();
    let blobs = BlobStore::open(dir.path().join("blobs")).unwrap();
    let queue = Queue::connect(
        &url,
        product_registry_with(blobs.clone(), None),
        fast_config(),
    )
    .await
    .unwrap();
    let db = queue.pool();
    let user = users::create_user(db, "alice", None, false).await.unwrap();
    let project = projects::create_project(db, "grasping", "", user.id)
        .await
        .unwrap();
    let (hx, hy, hz) = (0.02, 0.025, 0.04);
    let obj = box_obj(hx, hy, hz);
    let blob = blobs.put(obj.as_bytes()).await.unwrap();
    let object = insert_object(
        db,
        &NewObject {
            project_id: project.id,
            name: "box".into(),
            format: "obj".into(),
            sha256: blob.sha256,
            size_bytes: blob.size as i64,
            scale: 1.0,
            point_count: 8,
            triangle_count: 12,
            bbox: BoundingBox {
                min: [-hx, -hy, -hz],
                max: [hx, hy, hz],
            },
            created_by: Some(user.id),
            cloud: vec![[0.0, 0.0, 0.0]],
        },
    )
    .await
    .unwrap();
    World {
        _dir: dir,
        queue,
        project_id: project.id,
        user_id: user.id,
        object_id: object.id,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sample_then_evaluate_store_their_results_with_the_job() {
    let w = world().await;
    let pool = WorkerPool::start(
        w.queue.clone(),
        WorkerConfig {
            concurrency: 2,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let sample = w
        .queue
        .enqueue(
            NewJob::new(
                "sample",
                json!({
                    "object_id": w.object_id,
                    "constraint": { "axis": [0.0, 0.0, -1.0], "half_angle_deg": 30.0 },
                    "method": "antipodal",
                    "n": 24,
                    "seed": 7
                }),
            )
            .project(w.project_id.to_string())
            .created_by(w.user_id.to_string()),
        )
        .await
        .unwrap();
    let done = wait_terminal(&w.queue, sample.id, Duration::from_secs(60)).await;
    assert_eq!(done.status, JobStatus::Succeeded, "{done:#?}");
    let result = done.result.unwrap();
    let set_id = result["grasp_set_id"].as_i64().unwrap();
    let set = grasp_sets::get_grasp_set(w.queue.pool(), set_id)
        .await
        .unwrap();
    assert_eq!(set.job_id.as_deref(), Some(sample.id.to_string().as_str()));
    assert_eq!(set.object_id, w.object_id);
    assert!(!set.partial);
    // The set keeps the cone it was sampled for, with no constraint to refer to.
    assert_eq!(set.constraint_id, None);
    assert_eq!(
        set.cone,
        Some(grasp_sets::ConeSnapshot {
            axis: [0.0, 0.0, -1.0],
            half_angle_deg: 30.0
        })
    );
    let grasps = grasp_sets::grasps_of(w.queue.pool(), set_id).await.unwrap();
    assert!(
        grasps.len() >= 12 && grasps.len() <= 24,
        "{} grasps",
        grasps.len()
    );
    assert_eq!(result["grasps"].as_u64(), Some(grasps.len() as u64));
    for g in &grasps {
        assert_eq!(g.in_cone, Some(true));
        assert!(g.cone_angle_deg.unwrap() <= 30.0 + 1e-9);
        assert!(g.score.is_some());
    }

    let eval = w
        .queue
        .enqueue(
            NewJob::new(
                "evaluate",
                json!({ "grasp_set_id": set_id, "stage": "analytic" }),
            )
            .project(w.project_id.to_string()),
        )
        .await
        .unwrap();
    let done = wait_terminal(&w.queue, eval.id, Duration::from_secs(60)).await;
    assert_eq!(done.status, JobStatus::Succeeded, "{done:#?}");
    let result = done.result.unwrap();
    assert_eq!(result["evaluated"].as_u64(), Some(grasps.len() as u64));
    let grasps = grasp_sets::grasps_of(w.queue.pool(), set_id).await.unwrap();
    assert!(grasps.iter().all(|g| g.sim_outcome.is_some()));
    let successes = grasps
        .iter()
        .filter(|g| g.sim_outcome.as_ref().unwrap()["success"] == json!(true))
        .count();
    assert_eq!(result["succeeded"].as_u64(), Some(successes as u64));
    // Antipodal, collision-filtered grasps on a box close on parallel faces.
    assert!(
        successes * 2 >= grasps.len(),
        "{successes}/{} analytic successes",
        grasps.len()
    );
    pool.shutdown(Duration::from_secs(5)).await;
}

#[tokio::test]
async fn product_kinds_reject_bad_payloads_at_enqueue() {
    let w = world().await;
    let cone = json!({ "axis": [0.0, 0.0, 1.0], "half_angle_deg": 30.0 });
    let bad = [
        (
            "sample",
            json!({ "object_id": w.object_id, "constraint": cone, "method": "capgrasp-cr", "n": 10 }),
        ),
        (
            "sample",
            json!({ "object_id": w.object_id, "constraint": cone, "method": "antipodal", "n": 0 }),
        ),
        (
            "sample",
            json!({ "object_id": w.object_id, "method": "antipodal", "n": 5 }),
        ),
        (
            "sample",
            json!({ "object_id": w.object_id, "constraint": cone, "constraint_id": 1, "method": "antipodal", "n": 5 }),
        ),
        (
            "sample",
            json!({ "object_id": w.object_id, "constraint": { "axis": [0, 0, 0], "half_angle_deg": 30 }, "method": "antipodal", "n": 5 }),
        ),
        (
            "sample",
            json!({ "object_id": w.object_id, "constraint": { "axis": [0, 0, 1], "half_angle_deg": 300 }, "method": "antipodal", "n": 5 }),
        ),
        ("evaluate", json!({ "grasp_set_id": "seven" })),
        ("evaluate", json!({ "grasp_set_id": 1, "stage": "magic" })),
    ];
    for (kind, payload) in bad {
        let err = w
            .queue
            .enqueue(NewJob::new(kind, payload.clone()))
            .await
            .unwrap_err();
        assert!(
            matches!(err, JobError::InvalidPayload { .. }),
            "{kind} {payload}: {err}"
        );
    }
    assert!(w.queue.counts().await.unwrap().is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluating_a_missing_grasp_set_fails_once_with_a_clear_error() {
    let w = world().await;
    let pool = WorkerPool::start(
        w.queue.clone(),
        WorkerConfig {
            concurrency: 1,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    let job = w
        .queue
        .enqueue(NewJob::new("evaluate", json!({ "grasp_set_id": 4242 })))
        .await
        .unwrap();
    let done = wait_terminal(&w.queue, job.id, Duration::from_secs(20)).await;
    assert_eq!(done.status, JobStatus::Failed);
    assert_eq!(done.attempts, 1, "a missing input is not retried");
    assert!(done.last_error.unwrap().contains("not found"));
    pool.shutdown(Duration::from_secs(2)).await;
}

/// A second project beside the world's, with its own box, constraint and grasp set.
struct Other {
    project_id: i64,
    object_id: i64,
    constraint_id: i64,
    set_id: i64,
}

async fn other_project(w: &World) -> Other {
    let db = w.queue.pool();
    let owner = users::create_user(db, "bob", None, false).await.unwrap();
    let project = projects::create_project(db, "other", "", owner.id)
        .await
        .unwrap();
    let object = insert_object(
        db,
        &NewObject {
            project_id: project.id,
            name: "their box".into(),
            format: "obj".into(),
            sha256: objects::get_object(db, w.object_id).await.unwrap().sha256,
            size_bytes: 1,
            scale: 1.0,
            point_count: 8,
            triangle_count: 12,
            bbox: BoundingBox {
                min: [-0.02, -0.025, -0.04],
                max: [0.02, 0.025, 0.04],
            },
            created_by: Some(owner.id),
            cloud: vec![[0.0, 0.0, 0.0]],
        },
    )
    .await
    .unwrap();
    let constraint = constraints::create(
        db,
        &constraints::NewConstraint {
            project_id: project.id,
            object_id: Some(object.id),
            name: "down".into(),
            axis: [0.0, 0.0, -1.0],
            half_angle_deg: 30.0,
            frame: constraints::Frame::Object,
            created_by: Some(owner.id),
        },
    )
    .await
    .unwrap();
    let pose = capgrasp_models::Grasp::from_wxyz([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.15]).unwrap();
    let set = grasp_sets::create_grasp_set(
        db,
        &grasp_sets::NewGraspSet {
            project_id: project.id,
            object_id: object.id,
            constraint_id: Some(constraint.id),
            name: "theirs".into(),
            method: "antipodal".into(),
            params: json!({}),
            job_id: None,
            partial: false,
            created_by: Some(owner.id),
            cone: None,
        },
        &[grasp_sets::NewGrasp::from_pose(&pose)],
    )
    .await
    .unwrap();
    Other {
        project_id: project.id,
        object_id: object.id,
        constraint_id: constraint.id,
        set_id: set.id,
    }
}

/// (kind, payload, the field naming the other project's row)
fn foreign_payloads(w: &World, o: &Other) -> Vec<(&'static str, serde_json::Value, &'static str)> {
    let cone = json!({ "axis": [0.0, 0.0, -1.0], "half_angle_deg": 30.0 });
    vec![
        (
            "sample",
            json!({ "object_id": o.object_id, "constraint": cone, "method": "antipodal", "n": 4 }),
            "object_id",
        ),
        (
            "sample",
            json!({ "object_id": w.object_id, "constraint_id": o.constraint_id, "method": "antipodal", "n": 4 }),
            "constraint_id",
        ),
        (
            "evaluate",
            json!({ "grasp_set_id": o.set_id, "stage": "analytic" }),
            "grasp_set_id",
        ),
    ]
}

#[tokio::test]
async fn enqueue_refuses_ids_of_another_project_like_missing_ones() {
    let w = world().await;
    let o = other_project(&w).await;
    for (kind, payload, field) in foreign_payloads(&w, &o) {
        let mut missing = payload.clone();
        missing[field] = json!(999_999);
        let in_world =
            |p: serde_json::Value| NewJob::new(kind, p).project(w.project_id.to_string());
        let foreign = w
            .queue
            .enqueue(in_world(payload.clone()))
            .await
            .unwrap_err();
        let absent = w.queue.enqueue(in_world(missing)).await.unwrap_err();
        assert!(
            matches!(foreign, JobError::InputNotFound { .. }),
            "{kind} {payload}: {foreign}"
        );
        assert_eq!(
            foreign
                .to_string()
                .replace(&payload[field].to_string(), "N"),
            absent.to_string().replace("999999", "N"),
        );
        // Where every id it names lives, the same payload is accepted.
        if field != "constraint_id" {
            w.queue
                .enqueue(NewJob::new(kind, payload).project(o.project_id.to_string()))
                .await
                .unwrap();
        }
    }
    let counts = w.queue.counts().await.unwrap();
    assert_eq!(counts.iter().map(|(_, n)| n).sum::<u64>(), 2, "{counts:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kinds_refuse_ids_of_another_project_even_when_the_enqueue_check_is_bypassed() {
    let w = world().await;
    let o = other_project(&w).await;
    let db = w.queue.pool();
    let theirs = || async {
        serde_json::to_value(grasp_sets::grasps_of(db, o.set_id).await.unwrap()).unwrap()
    };
    let theirs_before = theirs().await;
    let mut ids = Vec::new();
    for (kind, payload, _) in foreign_payloads(&w, &o) {
        // Written straight into the queue's table, as a job of the world's project.
        let id = uuid::Uuid::now_v7();
        let now = chrono::Utc::now().timestamp_millis();
        sqlx::query(
            "INSERT INTO jobs (id, kind, payload, run_after, project_id, created_at) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?4)",
        )
        .bind(id.to_string())
        .bind(kind)
        .bind(payload.to_string())
        .bind(now)
        .bind(w.project_id.to_string())
        .execute(db)
        .await
        .unwrap();
        ids.push((id, kind, payload));
    }
    let pool = WorkerPool::start(
        w.queue.clone(),
        WorkerConfig {
            concurrency: 1,
            ..WorkerConfig::default()
        },
    )
    .unwrap();
    for (id, kind, payload) in ids {
        let done = wait_terminal(&w.queue, id, Duration::from_secs(30)).await;
        assert_eq!(
            done.status,
            JobStatus::Failed,
            "{kind} {payload}: {done:#?}"
        );
        assert_eq!(done.attempts, 1);
        let error = done.last_error.unwrap();
        assert!(error.contains("not found"), "{error}");
    }
    pool.shutdown(Duration::from_secs(2)).await;
    // Nothing of the other project changed, and no grasp set was made anywhere.
    assert_eq!(theirs().await, theirs_before);
    let sets: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM grasp_sets")
        .fetch_one(db)
        .await
        .unwrap();
    assert_eq!(sets, 1);
}
