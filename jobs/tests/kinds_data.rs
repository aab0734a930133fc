//! The data-making kinds end to end: `generate-dataset` (2 procedural objects), `train`
//! (both networks, one epoch each, tiny configs) on that dataset, `refine` with the
//! discriminator just trained, cancelling and resuming a training job, and payloads
//! refused at enqueue.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use nalgebra::{UnitQuaternion, Vector3};
use serde_json::{Value, json};

use capgrasp_jobs::{
    JobError, JobStatus, NewJob, Queue, WorkerConfig, WorkerPool, product_registry_with,
};
use capgrasp_models::Grasp;
use capgrasp_store::grasp_sets::{NewGrasp, NewGraspSet, create_grasp_set};
use capgrasp_store::objects::{BoundingBox, NewObject, insert_object};
use capgrasp_store::{BlobStore, grasp_sets, projects, users};
use common::*;

/// A backbone small enough that a training step takes milliseconds.
fn tiny_backbone() -> Value {
    json!({
        "num_points": 128,
        "levels": [
            {"npoint": 32, "radius": 0.04, "nsample": 8, "mlp": [16, 16]},
            {"npoint": 8, "radius": 0.08, "nsample": 8, "mlp": [16, 32]}
        ],
        "global_mlp": [32, 32],
        "fc": [32],
        "global_scale": 0.1
    })
}

fn tiny_training(epochs: usize, samples: usize) -> Value {
    json!({
        "epochs": epochs,
        "batch_size": 8,
        "samples_per_epoch": samples,
        "validation_samples": 16,
        "validation_fraction": 0.0,
        "seed": 1
    })
}

fn sampler_config(epochs: usize, samples: usize) -> Value {
    json!({
        "model": {"backbone": tiny_backbone(), "latent": 4},
        "training": tiny_training(epochs, samples)
    })
}

fn discriminator_config(epochs: usize, samples: usize) -> Value {
    json!({
        "model": {"backbone": tiny_backbone()},
        "training": tiny_training(epochs, samples)
    })
}

/// Two procedural objects, analytic labels only, few grasps and views: seconds to make.
fn tiny_recipe() -> Value {
    json!({
        // Both objects of this seed have successful grasps (seed 3's second has none).
        "seed": 1,
        "train": [{"type": "procedural", "count": 2}],
        "grasps_per_object": 48,
        "views_per_object": 2,
        "physics_fraction": 0.0,
        "camera": {"points": 256},
        "antipodal": {"collision_free_tries": 8}
    })
}

struct World {
    dir: tempfile::TempDir,
    blobs: BlobStore,
    queue: Queue,
}

async fn world(weights: Option<&Path>) -> World {
    let (dir, url) = temp_db();
    let blobs = BlobStore::open(dir.path().join("blobs")).unwrap();
    let queue = Queue::connect(
        &url,
        product_registry_with(blobs.clone(), weights),
        fast_config(),
    )
    .await
    .unwrap();
    World { dir, blobs, queue }
}

fn pool(queue: &Queue) -> WorkerPool {
    WorkerPool::start(
        queue.clone(),
        WorkerConfig {
            concurrency: 2,
            ..WorkerConfig::default()
        },
    )
    .unwrap()
}

async fn run_to_end(queue: &Queue, kind: &str, payload: Value, timeout: Duration) -> Value {
    let job = queue.enqueue(NewJob::new(kind, payload)).await.unwrap();
    let done = wait_terminal(queue, job.id, timeout).await;
    assert_eq!(done.status, JobStatus::Succeeded, "{done:#?}");
    assert!(!done.result_partial);
    done.result.unwrap()
}

fn invalid(result: Result<capgrasp_jobs::JobRecord, JobError>) -> String {
    match result {
        Err(JobError::InvalidPayload { message, .. }) => message,
        other => panic!("expected an invalid payload, got {other:?}"),
    }
}

#[tokio::test]
async fn bad_payloads_are_refused_at_enqueue() {
    let w = world(None).await;
    let q = &w.queue;
    let enqueue = |kind: &str, payload: Value| q.enqueue(NewJob::new(kind, payload));

    // generate-dataset: names, recipes, paths.
    for name in ["", "Big", "../up", "a/b", ".", &"x".repeat(65)] {
        let msg = invalid(
            enqueue(
                "generate-dataset",
                json!({"name": name, "recipe": tiny_recipe()}),
            )
            .await,
        );
        assert!(msg.contains("dataset name"), "{msg}");
    }
    let msg = invalid(enqueue("generate-dataset", json!({"name": "d"})).await);
    assert!(msg.contains("recipe"), "{msg}");
    let msg = invalid(enqueue("generate-dataset", json!({"name": "d", "recipe": {}})).await);
    assert!(msg.contains("no objects"), "{msg}");
    let msg = invalid(
        enqueue(
            "generate-dataset",
            json!({"name": "d", "recipe": {"train": [{"type": "procedural", "count": 1}], "grasps_per_object": 0}}),
        )
        .await,
    );
    assert!(msg.contains("grasps per object"), "{msg}");
    for path in ["/etc", "../outside", "meshes/../../x"] {
        let msg = invalid(
            enqueue(
                "generate-dataset",
                json!({"name": "d", "recipe": {"train": [{"type": "directory", "path": path, "scale": 1.0}]}}),
            )
            .await,
        );
        assert!(
            msg.contains("relative to the server's data folder"),
            "{msg}"
        );
    }
    let msg = invalid(
        enqueue(
            "generate-dataset",
            json!({"name": "d", "recipe": {"train": [{"type": "file", "path": "meshes/none.obj", "scale": 1.0}]}}),
        )
        .await,
    );
    assert!(msg.contains("does not exist"), "{msg}");
    let msg = invalid(
        enqueue(
            "generate-dataset",
            json!({"name": "d", "recipe": tiny_recipe(), "colour": "red"}),
        )
        .await,
    );
    assert!(msg.contains("unknown field"), "{msg}");

    // train: network, names, config, a dataset that is not there.
    let msg = invalid(
        enqueue(
            "train",
            json!({"network": "transformer", "dataset": "d", "out": "w"}),
        )
        .await,
    );
    assert!(msg.contains("unknown variant"), "{msg}");
    let msg = invalid(
        enqueue(
            "train",
            json!({"network": "sampler", "dataset": "../d", "out": "w"}),
        )
        .await,
    );
    assert!(msg.contains("dataset"), "{msg}");
    let msg = invalid(
        enqueue(
            "train",
            json!({"network": "sampler", "dataset": "d", "out": "W/x"}),
        )
        .await,
    );
    assert!(msg.contains("out"), "{msg}");
    let msg = invalid(
        enqueue(
            "train",
            json!({"network": "sampler", "dataset": "d", "out": "w", "config": {"training": {"epochs": 0}}}),
        )
        .await,
    );
    assert!(msg.contains("epochs"), "{msg}");
    let msg = invalid(
        enqueue(
            "train",
            json!({"network": "discriminator", "dataset": "d", "out": "w", "config": {"training": {"epohcs": 2}}}),
        )
        .await,
    );
    assert!(msg.contains("training.epohcs"), "{msg}");
    let msg = invalid(
        enqueue(
            "train",
            json!({"network": "sampler", "dataset": "d", "out": "w", "config": {"training": {"learning_rate": "fast"}}}),
        )
        .await,
    );
    assert!(msg.contains("config"), "{msg}");
    let msg = invalid(
        enqueue(
            "train",
            json!({"network": "sampler", "dataset": "missing", "out": "w"}),
        )
        .await,
    );
    assert!(msg.contains("generate-dataset"), "{msg}");

    // refine: ranges, and no weights.
    let msg = invalid(
        enqueue(
            "refine",
            json!({"grasp_set_id": 1, "mode": "sideways", "steps": 5}),
        )
        .await,
    );
    assert!(msg.contains("unknown variant"), "{msg}");
    for steps in [0, 201] {
        let msg = invalid(
            enqueue(
                "refine",
                json!({"grasp_set_id": 1, "mode": "constrained", "steps": steps}),
            )
            .await,
        );
        assert!(msg.contains("steps"), "{msg}");
    }
    let msg = invalid(enqueue("refine", json!({"grasp_set_id": 1, "mode": "constrained"})).await);
    assert!(msg.contains("discriminator weights"), "{msg}");
    let empty = tempfile::tempdir().unwrap();
    let w2 = world(Some(empty.path())).await;
    let msg = invalid(
        w2.queue
            .enqueue(NewJob::new(
                "refine",
                json!({"grasp_set_id": 1, "mode": "gradient", "steps": 3}),
            ))
            .await,
    );
    assert!(
        msg.contains("discriminator weights") && msg.contains("discriminator.safetensors"),
        "{msg}"
    );
    // Nothing reached the queue.
    assert!(q.counts().await.unwrap().is_empty());
}

/// A closed box mesh (metres) as OBJ text.
fn box_obj(h: [f64; 3]) -> String {
    let mut s = String::new();
    for i in 0..8 {
        let c = |bit: usize, v: f64| if i & bit == 0 { -v } else { v };
        s.push_str(&format!("v {} {} {}\n", c(1, h[0]), c(2, h[1]), c(4, h[2])));
    }
    for [a, b, c, d] in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        s.push_str(&format!("f {a} {b} {c}\nf {a} {c} {d}\n"));
    }
    s
}

/// A box object with a set of 12 grasps made for a top-down cone, 4 of them tilted out
/// of it; returns (set id, cone half-angle).
async fn grasp_set_to_refine(w: &World) -> i64 {
    let db = w.queue.pool();
    let user = users::create_user(db, "alice", None, false).await.unwrap();
    let project = projects::create_project(db, "p", "", user.id)
        .await
        .unwrap();
    let h = [0.02, 0.025, 0.04];
    let blob = w.blobs.put(box_obj(h).as_bytes()).await.unwrap();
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
                min: [-h[0], -h[1], -h[2]],
                max: h,
            },
            created_by: Some(user.id),
            cloud: vec![[0.0, 0.0, 0.0]],
        },
    )
    .await
    .unwrap();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let grasps: Vec<NewGrasp> = (0..12)
        .map(|i| {
            let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), i as f64 * 0.5);
            let tilt = if i % 3 == 0 {
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1.2)
            } else {
                UnitQuaternion::identity()
            };
            let rotation = tilt * down * roll;
            let pose = Grasp::new(rotation, Vector3::new(0.0, 0.0, 0.13));
            NewGrasp::from_pose(&pose)
        })
        .collect();
    let set = create_grasp_set(
        db,
        &NewGraspSet {
            project_id: project.id,
            object_id: object.id,
            constraint_id: None,
            cone: None,
            name: "by hand".into(),
            method: "manual".into(),
            params: json!({"cone": {"axis": [0.0, 0.0, -1.0], "half_angle_deg": 30.0}}),
            job_id: None,
            partial: false,
            created_by: Some(user.id),
        },
        &grasps,
    )
    .await
    .unwrap();
    set.id
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn generate_train_and_refine_end_to_end() {
    let w = world(None).await;
    let workers = pool(&w.queue);
    let data_dir = w.dir.path();

    let t = Instant::now();
    let made = run_to_end(
        &w.queue,
        "generate-dataset",
        json!({"name": "tiny", "recipe": tiny_recipe()}),
        Duration::from_secs(120),
    )
    .await;
    eprintln!("generate-dataset: {:.1} s", t.elapsed().as_secs_f64());
    assert_eq!(made["dataset"], "tiny");
    assert_eq!(made["objects"], 2);
    assert_eq!(made["generated"], 2);
    assert_eq!(made["partial"], false);
    assert!(made.get("out_dir").is_none(), "no server paths in results");
    let train_grasps = made["stats"]["train"]["grasps"].as_u64().unwrap();
    assert_eq!(train_grasps, 96);
    assert!(data_dir.join("datasets/tiny/manifest.json").is_file());
    assert!(data_dir.join("datasets/tiny/stats.json").is_file());

    // The same recipe again resumes: nothing is redone.
    let again = run_to_end(
        &w.queue,
        "generate-dataset",
        json!({"name": "tiny", "recipe": tiny_recipe()}),
        Duration::from_secs(60),
    )
    .await;
    assert_eq!(
        (again["generated"].as_u64(), again["skipped"].as_u64()),
        (Some(0), Some(2))
    );
    // Another recipe in the same folder is a clear permanent failure.
    let mut other = tiny_recipe();
    other["seed"] = json!(2);
    let job = w
        .queue
        .enqueue(NewJob::new(
            "generate-dataset",
            json!({"name": "tiny", "recipe": other}),
        ))
        .await
        .unwrap();
    let failed = wait_terminal(&w.queue, job.id, Duration::from_secs(60)).await;
    assert_eq!(failed.status, JobStatus::Failed, "{failed:#?}");
    assert_eq!(failed.attempts, 1, "not retried");
    assert!(failed.last_error.unwrap().contains("different recipe"));

    let t = Instant::now();
    let sampler = run_to_end(
        &w.queue,
        "train",
        json!({"network": "sampler", "dataset": "tiny", "out": "tiny", "config": sampler_config(1, 16)}),
        Duration::from_secs(120),
    )
    .await;
    eprintln!("train sampler: {:.1} s", t.elapsed().as_secs_f64());
    assert_eq!(sampler["network"], "sampler");
    assert_eq!(sampler["epochs_done"], 1);
    assert_eq!(sampler["report"]["epochs"].as_array().unwrap().len(), 1);
    assert!(sampler["final_train_loss"].as_f64().unwrap().is_finite());
    assert_eq!(sampler["summary"]["objects"], 2);
    assert_eq!(sampler["config"]["model"]["latent"], 4);
    let t = Instant::now();
    let disc = run_to_end(
        &w.queue,
        "train",
        json!({"network": "discriminator", "dataset": "tiny", "out": "tiny", "config": discriminator_config(1, 32)}),
        Duration::from_secs(120),
    )
    .await;
    eprintln!("train discriminator: {:.1} s", t.elapsed().as_secs_f64());
    assert_eq!(disc["epochs_done"], 1);
    let weights = data_dir.join("weights/tiny");
    for file in [
        "sampler.safetensors",
        "sampler.json",
        "discriminator.safetensors",
        "discriminator.json",
    ] {
        assert!(weights.join(file).is_file(), "{file} written");
    }
    workers.shutdown(Duration::from_secs(5)).await;

    // Refinement with the discriminator just trained, on a queue whose weights are it.
    let w = World {
        queue: Queue::connect(
            &format!("sqlite://{}", data_dir.join("jobs.db").display()),
            product_registry_with(w.blobs.clone(), Some(&weights)),
            fast_config(),
        )
        .await
        .unwrap(),
        ..w
    };
    let workers = pool(&w.queue);
    let parent = grasp_set_to_refine(&w).await;
    for mode in ["unconstrained", "constrained", "gradient"] {
        let job = w
            .queue
            .enqueue(NewJob::new(
                "refine",
                json!({"grasp_set_id": parent, "mode": mode, "steps": 4, "seed": 2}),
            ))
            .await
            .unwrap();
        let done = wait_terminal(&w.queue, job.id, Duration::from_secs(60)).await;
        assert_eq!(done.status, JobStatus::Succeeded, "{mode}: {done:#?}");
        let result = done.result.unwrap();
        assert_eq!(result["refined_from"], parent);
        assert_eq!(result["grasps"], 12);
        let id = result["grasp_set_id"].as_i64().unwrap();
        let set = grasp_sets::get_grasp_set(w.queue.pool(), id).await.unwrap();
        assert_eq!(set.method, "refine");
        assert_eq!(set.job_id.as_deref(), Some(job.id.to_string().as_str()));
        assert_eq!(set.params["refined_from"], parent);
        assert_eq!(set.params["mode"], mode);
        assert_eq!(set.params["parent_method"], "manual");
        assert_eq!(set.grasp_count, 12);
        let grasps = grasp_sets::grasps_of(w.queue.pool(), id).await.unwrap();
        assert!(
            grasps
                .iter()
                .all(|g| g.score.is_some_and(|s| (0.0..=1.0).contains(&s)))
        );
        if mode == "unconstrained" {
            // Each chain keeps its best state, which starts at the input grasp.
            let before = result["mean_score_before"].as_f64().unwrap();
            let after = result["mean_score_after"].as_f64().unwrap();
            assert!(after >= before - 1e-6, "{after} < {before}");
        } else {
            // The cone is enforced: the tilted grasps were brought into it.
            assert!(grasps.iter().all(|g| g.in_cone == Some(true)), "{mode}");
            assert!(
                grasps
                    .iter()
                    .all(|g| g.cone_angle_deg.unwrap() <= 30.0 + 1e-6)
            );
        }
    }
    // Sets sampled by a learned method record which weights made them.
    let object_id = grasp_sets::get_grasp_set(w.queue.pool(), parent)
        .await
        .unwrap()
        .object_id;
    let job = w
        .queue
        .enqueue(NewJob::new(
            "sample",
            json!({"object_id": object_id, "constraint": {"axis": [0.0, 0.0, 1.0], "half_angle_deg": 30.0}, "method": "capgrasp-nr", "n": 4}),
        ))
        .await
        .unwrap();
    let done = wait_terminal(&w.queue, job.id, Duration::from_secs(60)).await;
    assert_eq!(done.status, JobStatus::Succeeded, "{done:#?}");
    let id = done.result.unwrap()["grasp_set_id"].as_i64().unwrap();
    let set = grasp_sets::get_grasp_set(w.queue.pool(), id).await.unwrap();
    let fingerprint = set.params["weights"].as_str().unwrap().to_string();
    assert_eq!(fingerprint.len(), 12, "{fingerprint}");
    assert!(fingerprint.bytes().all(|b| b.is_ascii_hexdigit()));

    // A set that does not exist fails in the worker, permanently and clearly.
    let job = w
        .queue
        .enqueue(NewJob::new(
            "refine",
            json!({"grasp_set_id": 999_999, "mode": "constrained", "steps": 2}),
        ))
        .await
        .unwrap();
    let failed = wait_terminal(&w.queue, job.id, Duration::from_secs(30)).await;
    assert_eq!(failed.status, JobStatus::Failed);
    assert!(failed.last_error.unwrap().contains("not found"));
    workers.shutdown(Duration::from_secs(5)).await;
}

fn state_history(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("sampler_state.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .and_then(|v| v["history"].as_array().cloned())
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_training_stops_promptly_and_the_next_job_resumes_it() {
    let w = world(None).await;
    // The dataset through the library directly (what the generate-dataset job calls).
    let recipe: capgrasp_dataset::Recipe = serde_json::from_value(tiny_recipe()).unwrap();
    capgrasp_dataset::generate(
        &recipe,
        &w.dir.path().join("datasets/tiny"),
        &capgrasp_models::task::Silent,
    )
    .unwrap();
    let workers = pool(&w.queue);
    let payload = json!({
        "network": "sampler", "dataset": "tiny", "out": "resumable",
        // 20 short epochs (~60 ms each here): the cancel lands well before the end.
        "config": sampler_config(20, 32)
    });
    let out = w.dir.path().join("weights/resumable");
    let job = w
        .queue
        .enqueue(NewJob::new("train", payload.clone()))
        .await
        .unwrap();
    // Wait for the first checkpoint, then cancel.
    let t = Instant::now();
    while state_history(&out).is_empty() {
        assert!(t.elapsed() < Duration::from_secs(60), "no checkpoint");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let cancelled_at = Instant::now();
    w.queue.cancel(job.id).await.unwrap();
    let stopped = wait_terminal(&w.queue, job.id, Duration::from_secs(10)).await;
    let stop_time = cancelled_at.elapsed();
    assert!(
        stop_time < Duration::from_secs(2),
        "stopped after {stop_time:?}"
    );
    assert_eq!(stopped.status, JobStatus::Cancelled, "{stopped:#?}");
    assert!(stopped.result_partial);
    let partial = stopped.result.unwrap();
    assert_eq!(partial["partial"], true);
    let saved = state_history(&out);
    let done = saved.len();
    assert!((1..20).contains(&done), "{done} epochs checkpointed");
    assert_eq!(partial["epochs_done"].as_u64(), Some(done as u64));

    // The same payload again continues from the checkpoint instead of starting over.
    let resumed = run_to_end(&w.queue, "train", payload, Duration::from_secs(120)).await;
    let epochs = resumed["report"]["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 20);
    assert_eq!(
        &epochs[..done],
        &saved[..],
        "earlier epochs kept as checkpointed"
    );
    // A restart starts over.
    let fresh = run_to_end(
        &w.queue,
        "train",
        json!({
            "network": "sampler", "dataset": "tiny", "out": "resumable",
            "config": sampler_config(1, 8), "restart": true
        }),
        Duration::from_secs(60),
    )
    .await;
    assert_eq!(fresh["epochs_done"], 1);
    workers.shutdown(Duration::from_secs(5)).await;
}
