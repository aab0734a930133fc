//! A real server on an ephemeral loopback port, with a temporary data folder, and a
//! reqwest client that speaks to it.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::time::Duration;

use capgrasp_server::app::{self, Config, RunningServer};
use reqwest::{Client, Response, StatusCode};
use serde_json::{Value, json};

pub const ADMIN_TOKEN: &str = "test-admin-token-0123456789";
pub const ADMIN_PASSWORD: &str = "admin-password-for-tests";
/// Uploads over this size are refused in tests.
pub const UPLOAD_LIMIT: u64 = 256 * 1024;

pub struct TestServer {
    pub server: Option<RunningServer>,
    pub base: String,
    pub client: Client,
    pub dir: PathBuf,
    _tmp: Option<tempfile::TempDir>,
}

pub fn config(dir: &Path) -> Config {
    let mut c = Config::new(dir);
    c.bind = "127.0.0.1:0".parse().unwrap();
    c.workers = 1;
    c.max_upload_bytes = UPLOAD_LIMIT;
    c.admin_password = Some(ADMIN_PASSWORD.into());
    c.admin_token = Some(ADMIN_TOKEN.into());
    c.shutdown_grace = Duration::from_secs(5);
    c
}

impl TestServer {
    pub async fn start() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        let mut s = Self::start_in(&dir).await;
        s._tmp = Some(tmp);
        s
    }

    /// A server whose test configuration `adjust` changes first.
    pub async fn start_with(adjust: impl FnOnce(&mut Config)) -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let mut c = config(tmp.path());
        adjust(&mut c);
        let mut s = Self::start_config(c).await;
        s._tmp = Some(tmp);
        s
    }

    /// A server over an existing data folder (for restarts).
    pub async fn start_in(dir: &Path) -> Self {
        Self::start_config(config(dir)).await
    }

    /// A server over `dir` with the test configuration changed by `change`.
    pub async fn start_in_with(dir: &Path, change: impl FnOnce(&mut Config)) -> Self {
        let mut c = config(dir);
        change(&mut c);
        Self::start_config(c).await
    }

    async fn start_config(config: Config) -> Self {
        let dir = config.data_dir.clone();
        let server = app::start(config).await.expect("server starts");
        let base = format!("http://{}", server.addr);
        Self {
            server: Some(server),
            base,
            client: Client::new(),
            dir,
            _tmp: None,
        }
    }

    pub async fn stop(&mut self) {
        if let Some(s) = self.server.take() {
            s.shutdown().await.unwrap();
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}/api/v1{path}", self.base)
    }

    pub fn get(&self, token: &str, path: &str) -> reqwest::RequestBuilder {
        self.client.get(self.url(path)).bearer_auth(token)
    }

    pub fn post(&self, token: &str, path: &str, body: &Value) -> reqwest::RequestBuilder {
        self.client
            .post(self.url(path))
            .bearer_auth(token)
            .json(body)
    }

    pub fn patch(&self, token: &str, path: &str, body: &Value) -> reqwest::RequestBuilder {
        self.client
            .patch(self.url(path))
            .bearer_auth(token)
            .json(body)
    }

    pub fn delete(&self, token: &str, path: &str) -> reqwest::RequestBuilder {
        self.client.delete(self.url(path)).bearer_auth(token)
    }

    /// The id of the seeded demo project.
    pub async fn demo_project(&self) -> i64 {
        let projects = json_ok(self.get(ADMIN_TOKEN, "/projects").send().await.unwrap()).await;
        projects["items"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == "Demo")
            .expect("demo project")["id"]
            .as_i64()
            .unwrap()
    }

    /// A new user with `role` in `project` (when given); returns their API token.
    pub async fn user(&self, name: &str, project: Option<(i64, &str)>) -> String {
        let r = self
            .post(
                ADMIN_TOKEN,
                "/users",
                &json!({"username": name, "password": "password-of-user"}),
            )
            .send()
            .await
            .unwrap();
        assert_eq!(
            r.status(),
            StatusCode::CREATED,
            "{}",
            r.text().await.unwrap()
        );
        if let Some((project, role)) = project {
            let r = self
                .post(
                    ADMIN_TOKEN,
                    &format!("/projects/{project}/members"),
                    &json!({"username": name, "role": role}),
                )
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), StatusCode::OK, "{}", r.text().await.unwrap());
        }
        let r = self
            .post(
                ADMIN_TOKEN,
                "/tokens",
                &json!({"name": "test", "username": name}),
            )
            .send()
            .await
            .unwrap();
        let v = json_status(r, StatusCode::CREATED).await;
        v["token"].as_str().unwrap().to_string()
    }

    /// Upload `bytes` as `file_name` into `project`.
    pub async fn upload(
        &self,
        token: &str,
        file_name: &str,
        bytes: Vec<u8>,
        project: Option<i64>,
        scale: Option<f64>,
    ) -> Response {
        let mut form = reqwest::multipart::Form::new().part(
            "file",
            reqwest::multipart::Part::bytes(bytes).file_name(file_name.to_string()),
        );
        if let Some(p) = project {
            form = form.text("project", p.to_string());
        }
        if let Some(s) = scale {
            form = form.text("scale", s.to_string());
        }
        self.client
            .post(self.url("/objects"))
            .bearer_auth(token)
            .multipart(form)
            .send()
            .await
            .unwrap()
    }
}

/// The body of a 200 response as JSON.
pub async fn json_ok(r: Response) -> Value {
    json_status(r, StatusCode::OK).await
}

/// Assert the status and return the JSON body.
pub async fn json_status(r: Response, status: StatusCode) -> Value {
    let got = r.status();
    let text = r.text().await.unwrap();
    assert_eq!(got, status, "unexpected status; body: {text}");
    serde_json::from_str(&text).unwrap_or(Value::Null)
}

/// Assert a problem+json response with this status; returns the problem.
pub async fn problem(r: Response, status: StatusCode) -> Value {
    let got = r.status();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let text = r.text().await.unwrap();
    assert_eq!(got, status, "unexpected status; body: {text}");
    assert_eq!(ct, "application/problem+json", "body: {text}");
    let v: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["status"], status.as_u16());
    assert!(
        v["type"]
            .as_str()
            .unwrap()
            .starts_with("urn:capgrasp:problem:")
    );
    assert!(!v["title"].as_str().unwrap().is_empty());
    assert!(!v["detail"].as_str().unwrap().is_empty());
    v
}

/// A small real mesh from the test data vendored in the repository (tests/data/README.md;
/// scale 0.015 m per unit).
pub fn blob_obj() -> Vec<u8> {
    std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/data/objects/random/000.obj"
    ))
    .expect("vendored test data")
}

/// A tiny point cloud as XYZ text (a 5 cm cube's corners).
pub fn cube_xyz() -> Vec<u8> {
    let mut s = String::new();
    for x in [0.0, 0.05] {
        for y in [0.0, 0.05] {
            for z in [0.0, 0.05] {
                s.push_str(&format!("{x} {y} {z}\n"));
            }
        }
    }
    s.into_bytes()
}
