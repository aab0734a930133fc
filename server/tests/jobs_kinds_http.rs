//! The data-making job kinds over real HTTP: `generate-dataset` then `train` on it, their
//! results read back from `GET /api/v1/jobs/{id}`, and bad payloads refused with a 422.

mod api_common;

use std::time::{Duration, Instant};

use api_common::*;
use reqwest::StatusCode;
use serde_json::{Value, json};

fn tiny_recipe() -> Value {
    json!({
        "seed": 1,
        "train": [{"type": "procedural", "count": 2}],
        "grasps_per_object": 48,
        "views_per_object": 2,
        "physics_fraction": 0.0,
        "camera": {"points": 256},
        "antipodal": {"collision_free_tries": 8}
    })
}

fn tiny_sampler_config() -> Value {
    json!({
        "model": {
            "backbone": {
                "num_points": 128,
                "levels": [
                    {"npoint": 32, "radius": 0.04, "nsample": 8, "mlp": [16, 16]},
                    {"npoint": 8, "radius": 0.08, "nsample": 8, "mlp": [16, 32]}
                ],
                "global_mlp": [32, 32],
                "fc": [32],
                "global_scale": 0.1
            },
            "latent": 4
        },
        "training": {
            "epochs": 1, "batch_size": 8, "samples_per_epoch": 16,
            "validation_samples": 8, "validation_fraction": 0.0
        }
    })
}

async fn enqueue(s: &TestServer, body: Value) -> String {
    let job = json_status(
        s.post(ADMIN_TOKEN, "/jobs", &body).send().await.unwrap(),
        StatusCode::ACCEPTED,
    )
    .await;
    job["id"].as_str().unwrap().to_string()
}

async fn finished(s: &TestServer, id: &str) -> Value {
    let start = Instant::now();
    loop {
        let job = json_ok(
            s.get(ADMIN_TOKEN, &format!("/jobs/{id}"))
                .send()
                .await
                .unwrap(),
        )
        .await;
        if !matches!(job["status"].as_str(), Some("queued" | "running")) {
            return job;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "job {id} did not finish: {job}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn refused(s: &TestServer, body: Value) -> String {
    let p = problem(
        s.post(ADMIN_TOKEN, "/jobs", &body).send().await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    p["detail"].as_str().unwrap_or_default().to_string()
}

#[tokio::test]
async fn generate_a_dataset_then_train_on_it() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;

    // Data-making kinds need a server admin: an annotator is refused with 403.
    let annotator = s.user("anna", Some((project, "annotator"))).await;
    for kind in ["generate-dataset", "train", "benchmark"] {
        let r = s
            .post(
                &annotator,
                "/jobs",
                &json!({"kind": kind, "project_id": project}),
            )
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::FORBIDDEN, "{kind}");
    }

    let detail = refused(
        &s,
        json!({"kind": "generate-dataset", "project_id": project, "name": "../up", "recipe": tiny_recipe()}),
    )
    .await;
    assert!(detail.contains("dataset name"), "{detail}");
    let detail = refused(
        &s,
        json!({"kind": "train", "project_id": project, "network": "sampler", "dataset": "tiny", "out": "tiny"}),
    )
    .await;
    assert!(detail.contains("generate-dataset"), "{detail}");

    let id = enqueue(
        &s,
        json!({"kind": "generate-dataset", "project_id": project, "name": "tiny", "recipe": tiny_recipe()}),
    )
    .await;
    let job = finished(&s, &id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["result"]["dataset"], "tiny");
    assert_eq!(job["result"]["objects"], 2);
    assert_eq!(job["result"]["stats"]["train"]["grasps"], 96);
    let own = s.dir.join(format!("projects/{project}"));
    assert!(own.join("datasets/tiny/manifest.json").is_file());

    let detail = refused(
        &s,
        json!({"kind": "train", "project_id": project, "network": "sampler", "dataset": "tiny",
               "out": "tiny", "config": {"training": {"epochs": 1, "batchsize": 4}}}),
    )
    .await;
    assert!(detail.contains("training.batchsize"), "{detail}");

    let id = enqueue(
        &s,
        json!({"kind": "train", "project_id": project, "network": "sampler", "dataset": "tiny",
               "out": "tiny", "config": tiny_sampler_config()}),
    )
    .await;
    let job = finished(&s, &id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let result = &job["result"];
    assert_eq!(result["network"], "sampler");
    assert_eq!(result["out"], "tiny");
    assert_eq!(result["epochs_done"], 1);
    assert!(result["final_train_loss"].as_f64().unwrap().is_finite());
    assert_eq!(result["summary"]["objects"], 2);
    assert!(own.join("weights/tiny/sampler.safetensors").is_file());

    let listed = json_ok(
        s.get(ADMIN_TOKEN, "/jobs?kind=train&status=succeeded")
            .send()
            .await
            .unwrap(),
    )
    .await;
    let listed = listed.to_string();
    assert!(listed.contains(&id), "{listed}");
}
