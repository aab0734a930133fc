//! Jobs stay inside their project, over real HTTP: every id a payload names must be in
//! the job's project (404 otherwise, worded exactly as for an id that does not exist),
//! datasets and weights are per project, the heavy kinds are for server admins unless
//! `heavy_jobs` opens them to project admins, and `priority` is capped by role.

mod api_common;

use std::time::{Duration, Instant};

use api_common::*;
use capgrasp_server::routes::jobs::HeavyJobs;
use reqwest::StatusCode;
use serde_json::{Value, json};

/// An id no row has.
const MISSING: i64 = 987_654_321;

/// Project A (the demo project) with an annotator, a reviewer and a viewer; project B
/// with its own admin, an object, a constraint and a grasp set.
struct Two {
    a: i64,
    b: i64,
    annotator_a: String,
    reviewer_a: String,
    viewer_a: String,
    admin_b: String,
    object_a: i64,
    set_a: i64,
    object_b: i64,
    constraint_b: i64,
    set_b: i64,
}

async fn mesh_object(s: &TestServer, project: i64) -> i64 {
    let r = s
        .upload(
            ADMIN_TOKEN,
            "mesh.obj",
            blob_obj(),
            Some(project),
            Some(0.015),
        )
        .await;
    json_status(r, StatusCode::CREATED).await["id"]
        .as_i64()
        .unwrap()
}

async fn grasp_set(s: &TestServer, object: i64) -> i64 {
    let body = json!({"object_id": object, "method": "manual", "name": "hand-made",
        "grasps": [{"q": [1, 0, 0, 0], "p": [0, 0, 0.2]}, {"q": [0, 1, 0, 0], "p": [0, 0, -0.2]}]});
    json_status(
        s.post(ADMIN_TOKEN, "/grasp-sets", &body)
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await["id"]
        .as_i64()
        .unwrap()
}

async fn project(s: &TestServer, name: &str) -> i64 {
    json_status(
        s.post(ADMIN_TOKEN, "/projects", &json!({"name": name}))
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await["id"]
        .as_i64()
        .unwrap()
}

async fn two_projects(s: &TestServer) -> Two {
    let a = s.demo_project().await;
    let b = project(s, "B").await;
    let object_a = mesh_object(s, a).await;
    let set_a = grasp_set(s, object_a).await;
    let object_b = mesh_object(s, b).await;
    let constraint_b = json_status(
        s.post(
            ADMIN_TOKEN,
            "/constraints",
            &json!({"object_id": object_b, "axis": [0, 0, 1], "half_angle_deg": 45}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await["id"]
        .as_i64()
        .unwrap();
    let set_b = grasp_set(s, object_b).await;
    Two {
        a,
        b,
        annotator_a: s.user("anna", Some((a, "annotator"))).await,
        reviewer_a: s.user("rob", Some((a, "reviewer"))).await,
        viewer_a: s.user("vera", Some((a, "viewer"))).await,
        admin_b: s.user("bea", Some((b, "admin"))).await,
        object_a,
        set_a,
        object_b,
        constraint_b,
        set_b,
    }
}

async fn post_job(s: &TestServer, token: &str, body: &Value) -> reqwest::Response {
    s.post(token, "/jobs", body).send().await.unwrap()
}

/// `body` with `field` set to `value`.
fn with(body: &Value, field: &str, value: Value) -> Value {
    let mut b = body.clone();
    b[field] = value;
    b
}

/// What project B looks like to its admin: its grasp sets with every grasp (outcomes
/// included), its constraints, its objects and its jobs.
async fn snapshot(s: &TestServer, b: i64) -> Value {
    let mut out = json!({});
    for path in ["grasp-sets", "constraints", "objects", "jobs"] {
        out[path] = json_ok(
            s.get(ADMIN_TOKEN, &format!("/{path}?project_id={b}"))
                .send()
                .await
                .unwrap(),
        )
        .await;
    }
    let sets: Vec<i64> = out["grasp-sets"]["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_i64().unwrap())
        .collect();
    for id in sets {
        out[format!("set {id}")] = json_ok(
            s.get(ADMIN_TOKEN, &format!("/grasp-sets/{id}"))
                .send()
                .await
                .unwrap(),
        )
        .await;
    }
    out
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

#[tokio::test]
async fn payload_ids_of_another_project_are_refused_like_missing_ones() {
    let s = TestServer::start().await;
    let t = two_projects(&s).await;
    let before = snapshot(&s, t.b).await;

    let cone = json!({"axis": [0, 0, 1], "half_angle_deg": 45});
    // (kind's payload in project A, the field naming a row, B's id of that field)
    let cases = [
        (
            json!({"kind": "sample", "object_id": t.object_a, "constraint": cone, "method": "antipodal", "n": 4}),
            "object_id",
            t.object_b,
        ),
        (
            json!({"kind": "sample", "object_id": t.object_a, "constraint_id": t.constraint_b, "method": "antipodal", "n": 4}),
            "constraint_id",
            t.constraint_b,
        ),
        (
            json!({"kind": "evaluate", "grasp_set_id": t.set_a, "stage": "analytic"}),
            "grasp_set_id",
            t.set_b,
        ),
        (
            json!({"kind": "refine", "grasp_set_id": t.set_a, "mode": "constrained", "steps": 1}),
            "grasp_set_id",
            t.set_b,
        ),
    ];
    for (body, field, foreign) in &cases {
        // With the project named, and (where the id places the job) without.
        for body in [with(body, "project_id", json!(t.a)), body.clone()] {
            let missing = problem(
                post_job(&s, &t.annotator_a, &with(&body, field, json!(MISSING))).await,
                StatusCode::NOT_FOUND,
            )
            .await;
            let refused = problem(
                post_job(&s, &t.annotator_a, &with(&body, field, json!(foreign))).await,
                StatusCode::NOT_FOUND,
            )
            .await;
            assert_eq!(
                refused, missing,
                "{body}: another project's id is an oracle"
            );
        }
    }
    // Even an admin of the other project cannot carry its rows into this one.
    let both = s.user("bo", Some((t.a, "annotator"))).await;
    let r = s
        .post(
            ADMIN_TOKEN,
            &format!("/projects/{}/members", t.b),
            &json!({"username": "bo", "role": "admin"}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    problem(
        post_job(
            &s,
            &both,
            &json!({"kind": "evaluate", "project_id": t.a, "grasp_set_id": t.set_b}),
        )
        .await,
        StatusCode::NOT_FOUND,
    )
    .await;

    // Nothing was queued, and nothing in B changed.
    let jobs = json_ok(s.get(&t.annotator_a, "/jobs").send().await.unwrap()).await;
    assert_eq!(jobs["items"].as_array().unwrap().len(), 0, "{jobs}");
    assert_eq!(snapshot(&s, t.b).await, before);

    // The same payloads with the project's own ids run.
    for (body, _, _) in [&cases[0], &cases[2]] {
        let job = json_status(
            post_job(&s, &t.annotator_a, &with(body, "project_id", json!(t.a))).await,
            StatusCode::ACCEPTED,
        )
        .await;
        let job = finished(&s, job["id"].as_str().unwrap()).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        assert_eq!(job["project_id"], t.a.to_string());
    }
    assert_eq!(snapshot(&s, t.b).await, before);
}

fn tiny_recipe(seed: u64) -> Value {
    json!({
        "seed": seed,
        "train": [{"type": "procedural", "count": 1}],
        "held_out": [{"type": "procedural", "count": 1}],
        "grasps_per_object": 32,
        "views_per_object": 1,
        "physics_fraction": 0.0,
        "camera": {"points": 128},
        "antipodal": {"collision_free_tries": 8}
    })
}

async fn generated(s: &TestServer, token: &str, body: Value) -> Value {
    let job = json_status(post_job(s, token, &body).await, StatusCode::ACCEPTED).await;
    let job = finished(s, job["id"].as_str().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    job
}

#[tokio::test]
async fn heavy_kinds_are_for_server_admins_by_default() {
    let s = TestServer::start().await;
    let t = two_projects(&s).await;
    // Anyone can make a project and be its admin: that is not enough.
    let otto = s.user("otto", None).await;
    let own = json_status(
        s.post(&otto, "/projects", &json!({"name": "Otto's"}))
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await["id"]
        .as_i64()
        .unwrap();
    let dataset = |p: i64| json!({"kind": "generate-dataset", "project_id": p, "name": "d", "recipe": tiny_recipe(1)});
    for (token, p) in [(&otto, own), (&t.admin_b, t.b)] {
        for body in [
            dataset(p),
            json!({"kind": "train", "project_id": p, "network": "sampler", "dataset": "d", "out": "w"}),
            json!({"kind": "benchmark", "project_id": p, "dataset": "d"}),
        ] {
            let p = problem(post_job(&s, token, &body).await, StatusCode::FORBIDDEN).await;
            assert!(
                p["detail"].as_str().unwrap().contains("server admins"),
                "{p}"
            );
        }
    }
    // A viewer or annotator is refused by role, an outsider sees no project at all.
    problem(
        post_job(&s, &t.viewer_a, &dataset(t.a)).await,
        StatusCode::FORBIDDEN,
    )
    .await;
    problem(
        post_job(&s, &t.annotator_a, &dataset(t.a)).await,
        StatusCode::FORBIDDEN,
    )
    .await;
    problem(
        post_job(&s, &t.admin_b, &dataset(t.a)).await,
        StatusCode::NOT_FOUND,
    )
    .await;
    // A server admin runs them; the dataset lands in the project's folder.
    generated(&s, ADMIN_TOKEN, dataset(t.a)).await;
    assert!(
        s.dir
            .join(format!("projects/{}/datasets/d/manifest.json", t.a))
            .is_file()
    );
    assert!(!s.dir.join("datasets").exists());
}

#[tokio::test]
async fn with_project_admins_allowed_a_project_cannot_touch_anothers_datasets() {
    let s = TestServer::start_with(|c| c.heavy_jobs = HeavyJobs::ProjectAdmins).await;
    let t = two_projects(&s).await;
    // Project A's dataset `d`, made by the server admin.
    generated(
        &s,
        ADMIN_TOKEN,
        json!({"kind": "generate-dataset", "project_id": t.a, "name": "d", "recipe": tiny_recipe(1)}),
    )
    .await;
    let a_dir = s.dir.join(format!("projects/{}/datasets/d", t.a));
    let a_manifest = std::fs::read(a_dir.join("manifest.json")).unwrap();

    // B's admin cannot use A's dataset: in B the name does not exist, and the answer does
    // not list A's.
    for body in [
        json!({"kind": "train", "project_id": t.b, "network": "sampler", "dataset": "d", "out": "w"}),
        json!({"kind": "benchmark", "project_id": t.b, "dataset": "d", "methods": ["antipodal"]}),
    ] {
        let p = problem(
            post_job(&s, &t.admin_b, &body).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains("dataset"), "{detail}");
        assert!(
            !detail.contains(", d") && !detail.contains(": d"),
            "{detail}"
        );
    }
    // Nor run anything in A.
    problem(
        post_job(
            &s,
            &t.admin_b,
            &json!({"kind": "generate-dataset", "project_id": t.a, "name": "d",
                    "recipe": tiny_recipe(2), "resume": false}),
        )
        .await,
        StatusCode::NOT_FOUND,
    )
    .await;
    // Nor read A's folders (or the uploads) as mesh sources.
    for path in [format!("projects/{}/datasets/d", t.a), "blobs".to_string()] {
        let p = problem(
            post_job(
                &s,
                &t.admin_b,
                &json!({"kind": "generate-dataset", "project_id": t.b, "name": "x",
                        "recipe": {"train": [{"type": "directory", "path": path, "scale": 1.0}]}}),
            )
            .await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert!(
            p["detail"].as_str().unwrap().contains("server's own"),
            "{p}"
        );
    }

    // B's own `d`, made with another recipe and `resume: false` (which deletes the
    // folder of that name first): B's folder, A's untouched.
    generated(
        &s,
        &t.admin_b,
        json!({"kind": "generate-dataset", "project_id": t.b, "name": "d",
               "recipe": tiny_recipe(2), "resume": false}),
    )
    .await;
    assert_eq!(
        std::fs::read(a_dir.join("manifest.json")).unwrap(),
        a_manifest
    );
    let b_dir = s.dir.join(format!("projects/{}/datasets/d", t.b));
    assert_ne!(
        std::fs::read(b_dir.join("manifest.json")).unwrap(),
        a_manifest
    );

    // B trains on its own dataset; the weights are B's.
    let sampler = json!({
        "model": {"backbone": {"num_points": 64,
            "levels": [{"npoint": 16, "radius": 0.04, "nsample": 8, "mlp": [8, 8]}],
            "global_mlp": [16], "fc": [16], "global_scale": 0.1}, "latent": 4},
        "training": {"epochs": 1, "batch_size": 4, "samples_per_epoch": 8,
            "validation_samples": 4, "validation_fraction": 0.0}
    });
    let job = generated(
        &s,
        &t.admin_b,
        json!({"kind": "train", "project_id": t.b, "network": "sampler", "dataset": "d",
               "out": "w", "config": sampler}),
    )
    .await;
    assert_eq!(job["result"]["summary"]["objects"], 1, "{job}");
    assert!(
        s.dir
            .join(format!("projects/{}/weights/w/sampler.safetensors", t.b))
            .is_file()
    );
    assert!(!s.dir.join(format!("projects/{}/weights", t.a)).exists());
    // An annotator still cannot run heavy kinds.
    problem(
        post_job(
            &s,
            &t.annotator_a,
            &json!({"kind": "benchmark", "project_id": t.a, "dataset": "d"}),
        )
        .await,
        StatusCode::FORBIDDEN,
    )
    .await;
}

#[tokio::test]
async fn priority_is_capped_by_role() {
    let s = TestServer::start().await;
    let t = two_projects(&s).await;
    let noop =
        |p: i64, priority: Value| json!({"kind": "noop", "project_id": p, "priority": priority});
    for (token, project, max) in [
        (&t.annotator_a, t.a, 0),
        (&t.reviewer_a, t.a, 10),
        (&t.admin_b, t.b, 100),
        (&ADMIN_TOKEN.to_string(), t.a, 1000),
    ] {
        for ok in [max, -1000, -3] {
            let job = json_status(
                post_job(&s, token, &noop(project, json!(ok))).await,
                StatusCode::ACCEPTED,
            )
            .await;
            assert_eq!(job["priority"], ok);
        }
        for over in [json!(max + 1), json!(-1001), json!(i64::MAX)] {
            let p = problem(
                post_job(&s, token, &noop(project, over.clone())).await,
                StatusCode::UNPROCESSABLE_ENTITY,
            )
            .await;
            let detail = p["detail"].as_str().unwrap();
            assert!(
                detail.contains(&format!("between -1000 and {max}")),
                "{over}: {detail}"
            );
        }
    }
}
