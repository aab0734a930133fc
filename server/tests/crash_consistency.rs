//! Crash consistency of a real `capgrasp serve`: a scripted workload of uploads, grasp
//! sets, annotations and jobs, every request with an `Idempotency-Key` (some sent twice
//! on purpose), while the server is killed with SIGKILL at a random moment, 50 times over
//! the same data folder. After each restart the requests that got no answer are retried
//! with the same key, and the database is read back:
//!
//! - every acknowledged write (a 2xx received) is there exactly once, with the id the
//!   answer gave, and an acknowledged upload's file reads back whole;
//! - a write that was never acknowledged is there at most once;
//! - a retry with the same key answers with the first answer's id (no duplicate).
//!
//! `CAPGRASP_CRASH_ROUNDS` (default 50) and `CAPGRASP_CRASH_SEED` (default: the clock,
//! printed) repeat or lengthen a run.

mod api_common;

use std::collections::HashMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use api_common::{ADMIN_TOKEN, cube_xyz};
use rand::{Rng as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reqwest::{Client, StatusCode};
use serde_json::{Value, json};
use sqlx::Row;

const BIN: &str = env!("CARGO_BIN_EXE_capgrasp");
/// Concurrent clients of the workload.
const CLIENTS: usize = 4;

/// The workload's random source: ChaCha8, so a seed repeats a run.
struct Rng(ChaCha8Rng);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }
    fn next(&mut self) -> u64 {
        self.0.random()
    }
    fn below(&mut self, n: u64) -> u64 {
        self.0.random_range(0..n.max(1))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    Upload,
    GraspSet,
    Annotation,
    Job,
}

/// One write of the workload; its marker is its key, name, comment or tag.
#[derive(Debug, Clone)]
struct Write {
    kind: Kind,
    marker: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Outcome {
    /// A 2xx with this id.
    Acked(String),
    /// No answer (the server died first).
    Unanswered,
    /// The retry after the crash was refused as still in flight.
    Refused,
}

struct Server {
    child: Child,
    base: String,
}

impl Drop for Server {
    /// A failed assertion must not leave a server behind (it would hold the test's
    /// output open, and the test would never end).
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The servers' logs, appended start after start.
fn log_path(dir: &Path) -> std::path::PathBuf {
    dir.join("server.log")
}

async fn start(dir: &Path) -> Server {
    let port = free_port();
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log_path(dir))
        .unwrap();
    let child = Command::new(BIN)
        .args([
            "serve",
            "--workers",
            "1",
            "--no-demo",
            "--max-upload-mib",
            "1",
            "--frontend",
        ])
        .arg(dir.join("no-frontend"))
        .arg("--bind")
        .arg(format!("127.0.0.1:{port}"))
        .arg("--data-dir")
        .arg(dir)
        .env("CAPGRASP_ADMIN_TOKEN", ADMIN_TOKEN)
        .env("CAPGRASP_ADMIN_PASSWORD", "crash-test-password")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let mut server = Server {
        child,
        base: format!("http://127.0.0.1:{port}"),
    };
    // Restart until the health endpoint answers.
    let deadline = Instant::now() + Duration::from_secs(60);
    let client = Client::builder()
        .timeout(Duration::from_secs(5))
        .build()
        .unwrap();
    loop {
        if let Ok(r) = client
            .get(format!("{}/api/v1/health", server.base))
            .send()
            .await
            && r.status() == StatusCode::OK
        {
            return server;
        }
        if let Some(status) = server.child.try_wait().unwrap() {
            panic!(
                "the server over {} exited ({status}) before answering:\n{}",
                dir.display(),
                log_tail(dir)
            );
        }
        assert!(
            Instant::now() < deadline,
            "the server did not come up over {}:\n{}",
            dir.display(),
            log_tail(dir)
        );
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
}

/// The end of the servers' log, for a failure message.
fn log_tail(dir: &Path) -> String {
    let log = std::fs::read_to_string(log_path(dir)).unwrap_or_default();
    let start = log.len().saturating_sub(4000);
    log[log.floor_char_boundary(start)..].to_string()
}

fn kill(server: &mut Server) {
    server.child.kill().unwrap(); // SIGKILL
    server.child.wait().unwrap();
}

/// The records every write hangs on.
#[derive(Clone)]
struct Base {
    project: i64,
    object: i64,
    grasp: i64,
}

fn upload_bytes(marker: &str) -> Vec<u8> {
    // Distinct content per upload (uploads are content-addressed): one more point whose
    // coordinates spell the marker's numbers `cc-{round}-{client}-{i}`.
    let numbers: Vec<u64> = marker.split('-').filter_map(|n| n.parse().ok()).collect();
    let mut s = String::from_utf8(cube_xyz()).unwrap();
    s.push_str(&format!(
        "0.{:06} 0.{:06} 0.{:06}\n",
        numbers[0], numbers[1], numbers[2]
    ));
    s.into_bytes()
}

/// Send one write; `Some(id)` on a 2xx, `None` when no answer came; panics on any
/// other answer but a 409 (returned as `Err`).
async fn send(
    client: &Client,
    base: &str,
    b: &Base,
    w: &Write,
) -> Result<Option<(String, bool)>, String> {
    let url = |p: &str| format!("{base}/api/v1{p}");
    let req = match w.kind {
        Kind::Upload => client.post(url("/objects")).multipart(
            reqwest::multipart::Form::new()
                .part(
                    "file",
                    reqwest::multipart::Part::bytes(upload_bytes(&w.marker))
                        .file_name(format!("{}.xyz", w.marker)),
                )
                .text("name", w.marker.clone())
                .text("project", b.project.to_string()),
        ),
        Kind::GraspSet => client.post(url("/grasp-sets")).json(&json!({
            "object_id": b.object, "method": "manual", "name": w.marker,
            "grasps": [{"q": [1, 0, 0, 0], "p": [0, 0, 0.1]}, {"q": [0, 1, 0, 0], "p": [0, 0, 0.12]}],
        })),
        Kind::Annotation => client.post(url("/annotations")).json(&json!({
            "grasp_id": b.grasp, "label": "good", "comment": w.marker,
        })),
        Kind::Job => client.post(url("/jobs")).json(&json!({
            "kind": "noop", "project_id": b.project, "tag": w.marker,
        })),
    };
    let res = match req
        .bearer_auth(ADMIN_TOKEN)
        .header("idempotency-key", &w.marker)
        .send()
        .await
    {
        Ok(r) => r,
        Err(_) => return Ok(None),
    };
    let status = res.status();
    let replayed = res.headers().contains_key("idempotent-replayed");
    let Ok(text) = res.text().await else {
        return Ok(None);
    };
    if status == StatusCode::CONFLICT {
        return Err(text);
    }
    assert!(
        status.is_success(),
        "{w:?} answered {status}: {text} (a write of the workload must succeed)"
    );
    let v: Value = serde_json::from_str(&text).unwrap();
    let id = match &v["id"] {
        Value::String(s) => s.clone(),
        Value::Number(n) => n.to_string(),
        other => panic!("{w:?}: no id in {other}"),
    };
    Ok(Some((id, replayed)))
}

/// What the database holds for every marker of the workload.
async fn rows(dir: &Path) -> HashMap<(Kind, String), Vec<String>> {
    let url = format!("sqlite://{}?mode=ro", dir.join("capgrasp.db").display());
    let pool = sqlx::sqlite::SqlitePoolOptions::new()
        .max_connections(1)
        .connect(&url)
        .await
        .unwrap();
    let mut out: HashMap<(Kind, String), Vec<String>> = HashMap::new();
    for (kind, sql) in [
        (
            Kind::Upload,
            "SELECT name, CAST(id AS TEXT) FROM objects WHERE name LIKE 'cc-%'",
        ),
        (
            Kind::GraspSet,
            "SELECT name, CAST(id AS TEXT) FROM grasp_sets WHERE name LIKE 'cc-%'",
        ),
        (
            Kind::Annotation,
            "SELECT comment, CAST(id AS TEXT) FROM annotations WHERE comment LIKE 'cc-%'",
        ),
        (
            Kind::Job,
            "SELECT json_extract(payload, '$.tag'), id FROM jobs
             WHERE json_extract(payload, '$.tag') LIKE 'cc-%'",
        ),
    ] {
        for row in sqlx::query(sql).fetch_all(&pool).await.unwrap() {
            let marker: String = row.get(0);
            let id: String = row.get(1);
            out.entry((kind, marker)).or_default().push(id);
        }
    }
    pool.close().await;
    out
}

async fn setup(base: &str) -> Base {
    let client = Client::new();
    let url = |p: &str| format!("{base}/api/v1{p}");
    let project: Value = client
        .post(url("/projects"))
        .bearer_auth(ADMIN_TOKEN)
        .json(&json!({"name": "crash"}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let project = project["id"].as_i64().expect("project");
    let object: Value = client
        .post(url("/objects"))
        .bearer_auth(ADMIN_TOKEN)
        .multipart(
            reqwest::multipart::Form::new()
                .part(
                    "file",
                    reqwest::multipart::Part::bytes(cube_xyz()).file_name("base.xyz"),
                )
                .text("project", project.to_string()),
        )
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let object = object["id"].as_i64().expect("object");
    let set: Value = client
        .post(url("/grasp-sets"))
        .bearer_auth(ADMIN_TOKEN)
        .json(
            &json!({"object_id": object, "method": "manual", "name": "base",
                      "grasps": [{"q": [1, 0, 0, 0], "p": [0, 0, 0.1]}]}),
        )
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let grasp = set["grasps"][0]["id"].as_i64().expect("grasp");
    Base {
        project,
        object,
        grasp,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_writes_survive_kill_9_exactly_once() {
    let rounds: usize = std::env::var("CAPGRASP_CRASH_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(50);
    let seed = std::env::var("CAPGRASP_CRASH_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
        });
    eprintln!("crash_consistency: seed {seed}, {rounds} rounds (CAPGRASP_CRASH_SEED={seed})");
    let mut rng = Rng::new(seed);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();

    let mut server = start(dir).await;
    let base = setup(&server.base).await;
    let mut writes: Vec<Write> = Vec::new();
    let mut outcomes: Vec<Outcome> = Vec::new();
    let mut uploads: HashMap<String, Vec<u8>> = HashMap::new();
    let (mut acked, mut unanswered, mut refused, mut replays) = (0usize, 0usize, 0usize, 0usize);

    for round in 0..rounds {
        // The workload: CLIENTS clients write until the server dies under them.
        let kill_after = Duration::from_millis(rng.below(400));
        let mut tasks = Vec::new();
        for c in 0..CLIENTS {
            let client = Client::builder()
                .timeout(Duration::from_secs(20))
                .build()
                .unwrap();
            let server_base = server.base.clone();
            let b = base.clone();
            let mut local = Rng::new(rng.next());
            tasks.push(tokio::spawn(async move {
                let mut done: Vec<(Write, Outcome)> = Vec::new();
                for i in 0.. {
                    let kind = [Kind::Upload, Kind::GraspSet, Kind::Annotation, Kind::Job]
                        [local.below(4) as usize];
                    let w = Write {
                        kind,
                        marker: format!("cc-{round}-{c}-{i}"),
                    };
                    match send(&client, &server_base, &b, &w).await {
                        Ok(Some((id, _))) => {
                            // Sometimes retry at once, as a client that lost the answer would.
                            if local.below(4) == 0 {
                                match send(&client, &server_base, &b, &w).await {
                                    Ok(Some((again, replayed))) => {
                                        assert_eq!(again, id, "{w:?}: a retry made a new record");
                                        assert!(replayed, "{w:?}: a retry was not a replay");
                                    }
                                    Ok(None) => {}
                                    Err(e) => panic!("{w:?}: a retry of a finished request: {e}"),
                                }
                            }
                            done.push((w, Outcome::Acked(id)));
                        }
                        Ok(None) => {
                            done.push((w, Outcome::Unanswered));
                            return done;
                        }
                        Err(e) => panic!("{w:?}: 409 for a new key: {e}"),
                    }
                }
                done
            }));
        }
        tokio::time::sleep(kill_after).await;
        kill(&mut server);
        for t in tasks {
            for (w, o) in t.await.expect("client task") {
                if w.kind == Kind::Upload {
                    uploads.insert(w.marker.clone(), upload_bytes(&w.marker));
                }
                writes.push(w);
                outcomes.push(o);
            }
        }

        server = start(dir).await;
        // Retry what got no answer, with the same key, as a careful client does.
        let client = Client::builder()
            .timeout(Duration::from_secs(20))
            .build()
            .unwrap();
        for (w, o) in writes.iter().zip(outcomes.iter_mut()) {
            if *o != Outcome::Unanswered {
                continue;
            }
            let mut answer = Err(String::new());
            for _ in 0..3 {
                answer = send(&client, &server.base, &base, w).await;
                if matches!(answer, Ok(Some(_))) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            *o = match answer {
                Ok(Some((id, replayed))) => {
                    replays += usize::from(replayed);
                    Outcome::Acked(id)
                }
                Ok(None) => Outcome::Unanswered,
                Err(_) => Outcome::Refused,
            };
        }

        // Every acknowledged write exactly once; the others at most once.
        let found = rows(dir).await;
        for (w, o) in writes.iter().zip(&outcomes) {
            let ids = found.get(&(w.kind, w.marker.clone()));
            let n = ids.map_or(0, Vec::len);
            match o {
                Outcome::Acked(id) => {
                    assert_eq!(
                        n, 1,
                        "round {round} (seed {seed}): acknowledged {w:?} (id {id}) is stored {n} times: {ids:?}"
                    );
                    assert_eq!(
                        &ids.unwrap()[0],
                        id,
                        "round {round} (seed {seed}): {w:?} is stored under another id"
                    );
                }
                _ => assert!(
                    n <= 1,
                    "round {round} (seed {seed}): unacknowledged {w:?} is stored {n} times: {ids:?}"
                ),
            }
        }
        // The files of this round's acknowledged uploads read back whole.
        for (w, o) in writes.iter().zip(&outcomes) {
            if let (Kind::Upload, Outcome::Acked(id)) = (w.kind, o)
                && w.marker.starts_with(&format!("cc-{round}-"))
            {
                let r = client
                    .get(format!("{}/api/v1/objects/{id}/original", server.base))
                    .bearer_auth(ADMIN_TOKEN)
                    .send()
                    .await
                    .unwrap();
                assert_eq!(r.status(), StatusCode::OK, "{w:?}: the original is gone");
                let bytes = r.bytes().await.unwrap();
                assert_eq!(
                    bytes.as_ref(),
                    uploads[&w.marker].as_slice(),
                    "round {round} (seed {seed}): {w:?}: the original changed"
                );
            }
        }
    }
    kill(&mut server);
    for o in &outcomes {
        match o {
            Outcome::Acked(_) => acked += 1,
            Outcome::Unanswered => unanswered += 1,
            Outcome::Refused => refused += 1,
        }
    }
    eprintln!(
        "crash_consistency: {rounds} kills, {} writes: {acked} acknowledged ({replays} by a replay after restart), {unanswered} never answered, {refused} retries refused as still running",
        writes.len()
    );
    assert!(
        acked >= rounds,
        "too few writes were acknowledged ({acked}) for the test to mean anything"
    );
}
