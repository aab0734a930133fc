//! Over HTTP: uploads wait for a parse slot and get 503 with Retry-After when none
//! frees up in time; scales and cone half-angles outside their range get 422, never a
//! silent substitute.

mod api_common;

use std::time::{Duration, Instant};

use api_common::{ADMIN_TOKEN, config, cube_xyz, json_status, problem};
use capgrasp_server::app;
use reqwest::StatusCode;
use serde_json::{Value, json};

struct Server {
    running: Option<app::RunningServer>,
    base: String,
    client: reqwest::Client,
    _tmp: tempfile::TempDir,
}

impl Server {
    async fn start(edit: impl FnOnce(&mut app::Config)) -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let mut cfg = config(tmp.path());
        cfg.workers = 0;
        edit(&mut cfg);
        let running = app::start(cfg).await.expect("server starts");
        Self {
            base: format!("http://{}/api/v1", running.addr),
            running: Some(running),
            client: reqwest::Client::new(),
            _tmp: tmp,
        }
    }

    fn state(&self) -> &app::AppState {
        &self.running.as_ref().unwrap().state
    }

    async fn upload(&self, name: &str, bytes: Vec<u8>, scale: Option<&str>) -> reqwest::Response {
        let mut form = reqwest::multipart::Form::new().part(
            "file",
            reqwest::multipart::Part::bytes(bytes).file_name(name.to_string()),
        );
        if let Some(s) = scale {
            form = form.text("scale", s.to_string());
        }
        self.client
            .post(format!("{}/objects", self.base))
            .bearer_auth(ADMIN_TOKEN)
            .multipart(form)
            .send()
            .await
            .unwrap()
    }

    async fn send(&self, method: reqwest::Method, path: &str, body: &Value) -> reqwest::Response {
        self.client
            .request(method, format!("{}{path}", self.base))
            .bearer_auth(ADMIN_TOKEN)
            .json(body)
            .send()
            .await
            .unwrap()
    }

    async fn object_count(&self) -> usize {
        let r = self
            .client
            .get(format!("{}/objects", self.base))
            .bearer_auth(ADMIN_TOKEN)
            .send()
            .await
            .unwrap();
        json_status(r, StatusCode::OK).await["items"]
            .as_array()
            .unwrap()
            .len()
    }

    async fn stop(mut self) {
        if let Some(s) = self.running.take() {
            s.shutdown().await.unwrap();
        }
    }
}

#[tokio::test]
async fn uploads_get_503_with_retry_after_while_every_parse_slot_is_busy() {
    let server = Server::start(|c| {
        c.max_concurrent_parses = 1;
        c.parse_wait = Duration::from_millis(300);
    })
    .await;
    let before = server.object_count().await;
    // Another parse holds the only slot.
    let slot = server.state().parses.clone().acquire_owned().await.unwrap();
    let started = Instant::now();
    let r = server.upload("cube.xyz", cube_xyz(), None).await;
    let waited = started.elapsed();
    let retry_after = r
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().to_string());
    let p = problem(r, StatusCode::SERVICE_UNAVAILABLE).await;
    assert_eq!(p["type"], "urn:capgrasp:problem:busy");
    assert!(p["detail"].as_str().unwrap().contains("parse slot"), "{p}");
    assert_eq!(retry_after.as_deref(), Some("1"));
    assert!(waited >= Duration::from_millis(300), "{waited:?}");
    assert_eq!(
        server.object_count().await,
        before,
        "a refused upload stores nothing"
    );

    // A slot that frees up while the upload waits lets it through.
    let release = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(100)).await;
        drop(slot);
    });
    let r = server.upload("cube.xyz", cube_xyz(), None).await;
    json_status(r, StatusCode::CREATED).await;
    release.await.unwrap();
    assert_eq!(server.object_count().await, before + 1);
    server.stop().await;
}

#[tokio::test]
async fn scales_outside_the_range_get_422_and_store_nothing() {
    let server = Server::start(|_| {}).await;
    let before = server.object_count().await;
    // 1e38 is a valid f32 factor, but takes the cube's 0.05 m corner to ~5e36: fine;
    // 1e38 on a coordinate of 10 is infinite.
    let big = b"0 0 0\n10 0 0\n0 10 0\n0 0 10\n".to_vec();
    let r = server.upload("big.xyz", big, Some("1e38")).await;
    let p = problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    let detail = p["detail"].as_str().unwrap();
    assert!(detail.contains("infinite"), "{detail}");
    for scale in ["1e300", "0", "-1", "-0.001", "NaN", "inf", "1e-50"] {
        let r = server.upload("cube.xyz", cube_xyz(), Some(scale)).await;
        let p = problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains("invalid scale"), "{scale}: {detail}");
    }
    assert_eq!(server.object_count().await, before);
    // A valid scale is stored as given, not replaced.
    let r = server.upload("cube.xyz", cube_xyz(), Some("0.5")).await;
    let object = json_status(r, StatusCode::CREATED).await;
    assert_eq!(object["scale"], 0.5);
    server.stop().await;
}

#[tokio::test]
async fn half_angles_outside_0_to_180_get_422_never_a_clamp() {
    let server = Server::start(|_| {}).await;
    let r = server.upload("cube.xyz", cube_xyz(), None).await;
    let object = json_status(r, StatusCode::CREATED).await;
    let object_id = object["id"].as_i64().unwrap();
    let cone = |half: f64| json!({"object_id": object_id, "name": "c", "axis": [0.0, 0.0, 1.0], "half_angle_deg": half});
    for half in [0.0, -5.0, 200.0, 180.000001] {
        let r = server
            .send(reqwest::Method::POST, "/constraints", &cone(half))
            .await;
        let p = problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
        assert!(
            p["detail"].as_str().unwrap().contains("half-angle"),
            "{half}: {p}"
        );
    }
    let r = server
        .send(reqwest::Method::POST, "/constraints", &cone(180.0))
        .await;
    let created = json_status(r, StatusCode::CREATED).await;
    assert_eq!(created["half_angle_deg"], 180.0);
    let id = created["id"].as_i64().unwrap();
    for half in [0.0, -5.0, 200.0] {
        let r = server
            .send(
                reqwest::Method::PATCH,
                &format!("/constraints/{id}"),
                &json!({"half_angle_deg": half}),
            )
            .await;
        problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    }
    // A sampling job with an inline cone is refused at enqueue.
    for half in [0.0, -5.0, 200.0] {
        let r = server
            .send(
                reqwest::Method::POST,
                "/jobs",
                &json!({"kind": "sample", "object_id": object_id, "method": "antipodal", "n": 4,
                    "constraint": {"axis": [0.0, 0.0, 1.0], "half_angle_deg": half}}),
            )
            .await;
        let p = problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
        assert!(
            p["detail"].as_str().unwrap().contains("half-angle"),
            "{half}: {p}"
        );
    }
    server.stop().await;
}
