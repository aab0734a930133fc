//! Limits and protections over real HTTP: idempotency keys after a crash, temporary
//! upload files beside a worker, restarts with the bootstrap token in every state,
//! CSRF whatever the content type, connection and body timeouts, the early 413, text
//! limits, login throttling and login CSRF, security headers, token use times, the
//! database file's mode and durability, and listings filtered by foreign ids.

mod api_common;

use std::path::Path;
use std::time::{Duration, Instant};

use api_common::*;
use capgrasp_server::app::Config;
use reqwest::StatusCode;
use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// A server over `dir` with the test configuration changed by `change`, whose client
/// does not follow redirects.
async fn start_with(dir: &Path, change: impl FnOnce(&mut Config)) -> TestServer {
    let mut s = TestServer::start_in_with(dir, change).await;
    s.client = no_redirects();
    s
}

fn no_redirects() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

fn addr_of(s: &TestServer) -> String {
    s.base.trim_start_matches("http://").to_string()
}

/// Read from `stream` until the server closes it; the bytes and how long it took.
/// Panics if it stays open past `limit`.
async fn read_until_closed(stream: &mut TcpStream, limit: Duration) -> (String, Duration) {
    let started = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match tokio::time::timeout_at(
            tokio::time::Instant::from_std(started + limit),
            stream.read(&mut buf),
        )
        .await
        {
            Err(_) => panic!(
                "the connection is still open after {limit:?}; read so far: {}",
                String::from_utf8_lossy(&got)
            ),
            Ok(Ok(0)) | Ok(Err(_)) => break,
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
        }
    }
    (
        String::from_utf8_lossy(&got).into_owned(),
        started.elapsed(),
    )
}

async fn login(s: &TestServer, password: &str, username: &str) -> reqwest::Response {
    s.client
        .post(s.url("/auth/login"))
        .json(&json!({"username": username, "password": password}))
        .send()
        .await
        .unwrap()
}

/// A browser session: the cookie header value and the CSRF token.
async fn session(s: &TestServer) -> (String, String) {
    let r = login(s, ADMIN_PASSWORD, "admin").await;
    assert_eq!(r.status(), StatusCode::OK);
    let cookie = r
        .headers()
        .get_all("set-cookie")
        .iter()
        .map(|v| v.to_str().unwrap().split(';').next().unwrap().to_string())
        .find(|c| c.starts_with("capgrasp_session="))
        .unwrap();
    let body: Value = r.json().await.unwrap();
    (cookie, body["csrf_token"].as_str().unwrap().to_string())
}

// ---- idempotency keys after a crash ----

#[tokio::test]
async fn an_idempotency_key_left_in_flight_by_a_dead_process_runs_on_retry() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = start_with(tmp.path(), |_| {}).await;
    s.stop().await;
    // What a server killed in the middle of `POST /projects` leaves behind: the key
    // claimed (committed before the handler ran), never completed, never renewed.
    let body = json!({"name": "made after the crash"});
    let bytes = serde_json::to_vec(&body).unwrap();
    let fingerprint = hex::encode(<sha2::Sha256 as sha2::Digest>::digest(&bytes));
    let db = capgrasp_store::connect(&config(tmp.path()).database_url())
        .await
        .unwrap();
    let admin = capgrasp_store::users::find_user(&db, "admin")
        .await
        .unwrap()
        .unwrap();
    let lease = Duration::from_secs(2);
    let claimed = Instant::now();
    let claim = capgrasp_store::idempotency::claim(
        &db,
        admin.id,
        "crash-key",
        "POST",
        "/projects",
        &fingerprint,
        lease,
    )
    .await
    .unwrap();
    assert!(matches!(
        claim,
        capgrasp_store::idempotency::Claim::Fresh(_)
    ));
    db.close().await;

    let mut s = start_with(tmp.path(), |_| {}).await;
    let send = || {
        s.post(ADMIN_TOKEN, "/projects", &body)
            .header("Idempotency-Key", "crash-key")
            .send()
    };
    let r = send().await.unwrap();
    if claimed.elapsed() < lease {
        // Within the dead process's lease a retry is told when to come back.
        assert_eq!(r.status(), StatusCode::CONFLICT);
        let wait: u64 = r.headers()["retry-after"]
            .to_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!((1..=2).contains(&wait), "Retry-After {wait}");
        tokio::time::sleep(lease.saturating_sub(claimed.elapsed()) + Duration::from_millis(200))
            .await;
    }
    // Past the lease the retry runs (it answered 409 forever before).
    let r = send().await.unwrap();
    let first = json_status(r, StatusCode::CREATED).await;
    assert_eq!(first["name"], "made after the crash");
    // And is remembered like any first request.
    let again = send().await.unwrap();
    assert_eq!(again.headers()["idempotent-replayed"], "true");
    assert_eq!(json_status(again, StatusCode::CREATED).await, first);
    s.stop().await;
}

// ---- temporary upload files belong to their process ----

#[tokio::test]
async fn a_worker_opening_the_blob_store_keeps_the_servers_running_upload() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    let boundary = "capgrasp-test-boundary";
    let head = format!(
        "--{boundary}\r\nContent-Disposition: form-data; name=\"project\"\r\n\r\n{project}\r\n\
         --{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"cube.xyz\"\r\n\
         Content-Type: application/octet-stream\r\n\r\n"
    );
    let file = cube_xyz();
    let (first, second) = file.split_at(file.len() / 2);
    let tail = format!("\r\n--{boundary}--\r\n");
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Vec<u8>, std::io::Error>>(4);
    let upload = {
        let req = s
            .client
            .post(s.url("/objects"))
            .bearer_auth(ADMIN_TOKEN)
            .header(
                "content-type",
                format!("multipart/form-data; boundary={boundary}"),
            )
            .body(reqwest::Body::wrap_stream(
                tokio_stream::wrappers::ReceiverStream::new(rx),
            ));
        tokio::spawn(req.send())
    };
    let mut part = head.into_bytes();
    part.extend_from_slice(first);
    tx.send(Ok(part)).await.unwrap();
    // Wait until the server holds a temporary file for the upload.
    let tmp_root = s.dir.join("blobs/tmp");
    let part_files = || {
        std::fs::read_dir(&tmp_root)
            .unwrap()
            .flat_map(|d| std::fs::read_dir(d.unwrap().path()).unwrap())
            .map(|f| f.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "part"))
            .collect::<Vec<_>>()
    };
    let deadline = Instant::now() + Duration::from_secs(10);
    while part_files().is_empty() {
        assert!(Instant::now() < deadline, "no temporary file appeared");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // `capgrasp worker` opens the same blob store while the upload runs.
    let worker_blobs = capgrasp_store::BlobStore::open(s.dir.join("blobs")).unwrap();
    assert_eq!(part_files().len(), 1, "the running upload's file is kept");
    let mut rest = second.to_vec();
    rest.extend_from_slice(tail.as_bytes());
    tx.send(Ok(rest)).await.unwrap();
    drop(tx);
    let r = upload.await.unwrap().unwrap();
    let object = json_status(r, StatusCode::CREATED).await;
    assert_eq!(object["point_count"], 8);
    drop(worker_blobs);

    // A real worker process killed with SIGKILL leaves its temporary folder behind; the
    // next process to open the store removes it, and leaves the server's alone.
    let folders = || {
        std::fs::read_dir(&tmp_root)
            .unwrap()
            .map(|d| d.unwrap().path())
            .collect::<std::collections::BTreeSet<_>>()
    };
    let before = folders();
    let mut worker = std::process::Command::new(env!("CARGO_BIN_EXE_capgrasp"))
        .args(["worker", "--concurrency", "1", "--data-dir"])
        .arg(&s.dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while folders().len() == before.len() {
        assert!(
            Instant::now() < deadline,
            "the worker made no temporary folder"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let worker_folder = folders().difference(&before).next().unwrap().clone();
    worker.kill().unwrap();
    worker.wait().unwrap();
    assert!(worker_folder.exists(), "SIGKILL leaves it behind");
    let next = capgrasp_store::BlobStore::open(s.dir.join("blobs")).unwrap();
    assert!(
        !worker_folder.exists(),
        "a dead process's folder is removed"
    );
    assert!(
        before.iter().all(|f| f.exists()),
        "the server's folder is kept"
    );
    drop(next);
}

// ---- the bootstrap admin token at every start ----

#[tokio::test]
async fn start_is_idempotent_whatever_the_bootstrap_token_and_database_hold() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let me = |s: &TestServer, token: &str| s.get(token, "/auth/me").send();

    // Empty database, no token configured.
    let mut s = start_with(dir, |c| c.admin_token = None).await;
    assert_eq!(
        me(&s, ADMIN_TOKEN).await.unwrap().status(),
        StatusCode::UNAUTHORIZED
    );
    s.stop().await;
    // Seeded database, token configured for the first time: registered.
    let mut s = start_with(dir, |_| {}).await;
    json_ok(me(&s, ADMIN_TOKEN).await.unwrap()).await;
    s.stop().await;
    // Token configured and already stored: nothing to do.
    let mut s = start_with(dir, |_| {}).await;
    json_ok(me(&s, ADMIN_TOKEN).await.unwrap()).await;
    let tokens = json_ok(s.get(ADMIN_TOKEN, "/tokens").send().await.unwrap()).await;
    let bootstrap: Vec<&Value> = tokens
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["name"] == "CAPGRASP_ADMIN_TOKEN")
        .collect();
    assert_eq!(bootstrap.len(), 1, "stored once: {tokens}");
    // Revoke it, then restart with it still configured (this exited with a UNIQUE
    // constraint failure before).
    let r = s
        .delete(ADMIN_TOKEN, &format!("/tokens/{}", bootstrap[0]["id"]))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    s.stop().await;
    for _ in 0..2 {
        let mut s = start_with(dir, |_| {}).await;
        assert_eq!(
            me(&s, ADMIN_TOKEN).await.unwrap().status(),
            StatusCode::UNAUTHORIZED,
            "a revoked bootstrap token stays revoked"
        );
        s.stop().await;
    }
    // Unset: starts; a new secret: registered beside the revoked one.
    let mut s = start_with(dir, |c| c.admin_token = None).await;
    s.stop().await;
    let fresh = "a-new-bootstrap-token-0123456789";
    let mut s = start_with(dir, |c| c.admin_token = Some(fresh.into())).await;
    json_ok(me(&s, fresh).await.unwrap()).await;
    assert_eq!(
        me(&s, ADMIN_TOKEN).await.unwrap().status(),
        StatusCode::UNAUTHORIZED
    );
    s.stop().await;
}

// ---- CSRF whatever the content type ----

#[tokio::test]
async fn cookie_requests_need_the_csrf_token_whatever_the_content_type() {
    let s = TestServer::start().await;
    let (cookie, csrf) = session(&s).await;
    let post = |path: &str, content_type: Option<&str>, body: &str| {
        let mut r = s
            .client
            .post(s.url(path))
            .header("cookie", &cookie)
            .body(body.to_string());
        if let Some(ct) = content_type {
            r = r.header("content-type", ct);
        }
        r.send()
    };
    let form = Some("application/x-www-form-urlencoded");
    // Body-less form posts (these passed before), and other content types.
    for (path, ct, body) in [
        ("/auth/logout", form, ""),
        (
            "/jobs/0195f1a2-0000-7000-8000-000000000000/cancel",
            form,
            "",
        ),
        ("/auth/logout", Some("text/plain"), "x"),
        (
            "/auth/logout",
            Some("multipart/form-data; boundary=b"),
            "--b--\r\n",
        ),
        ("/auth/logout", None, ""),
        ("/auth/logout", form, "csrf_token=forged"),
        ("/auth/logout", form, &format!("csrf_token={}", &csrf[..63])),
    ] {
        let r = post(path, ct, body).await.unwrap();
        problem(r, StatusCode::FORBIDDEN).await;
    }
    // Still signed in after all of those.
    let me = s
        .client
        .get(s.url("/auth/me"))
        .header("cookie", &cookie)
        .send()
        .await
        .unwrap();
    assert_eq!(me.status(), StatusCode::OK);
    // The token in a form field counts as in the header.
    let r = post("/auth/logout", form, &format!("a=1&csrf_token={csrf}"))
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    let me = s
        .client
        .get(s.url("/auth/me"))
        .header("cookie", &cookie)
        .send()
        .await
        .unwrap();
    assert_eq!(me.status(), StatusCode::UNAUTHORIZED);
}

// ---- timeouts and the early 413 ----

async fn timeout_server() -> TestServer {
    TestServer::start_with(|c| {
        c.header_timeout = Duration::from_secs(1);
        c.body_idle_timeout = Duration::from_secs(1);
        c.body_timeout = Duration::from_secs(3);
    })
    .await
}

#[tokio::test]
async fn half_sent_headers_and_idle_connections_are_closed() {
    let s = timeout_server().await;
    // A request head that never ends.
    let mut c = TcpStream::connect(addr_of(&s)).await.unwrap();
    c.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Slow: ")
        .await
        .unwrap();
    let (_, took) = read_until_closed(&mut c, Duration::from_secs(5)).await;
    assert!(took >= Duration::from_millis(900), "closed after {took:?}");
    // Fewer bytes than it takes to tell HTTP/1 from HTTP/2, and a silent connection.
    for start in [&b"GET /"[..], &b""[..]] {
        let mut c = TcpStream::connect(addr_of(&s)).await.unwrap();
        c.write_all(start).await.unwrap();
        read_until_closed(&mut c, Duration::from_secs(5)).await;
    }
    // A keep-alive connection with nothing more to ask.
    let mut c = TcpStream::connect(addr_of(&s)).await.unwrap();
    c.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    let (got, took) = read_until_closed(&mut c, Duration::from_secs(5)).await;
    assert!(got.starts_with("HTTP/1.1 200"), "{got}");
    assert!(took >= Duration::from_millis(900), "closed after {took:?}");
}

#[tokio::test]
async fn stalled_and_trickled_bodies_time_out_and_leave_no_temporary_file() {
    let s = timeout_server().await;
    let upload_head = |len: usize| {
        format!(
            "POST /api/v1/objects HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {ADMIN_TOKEN}\r\n\
             Content-Type: multipart/form-data; boundary=b\r\nContent-Length: {len}\r\n\r\n\
             --b\r\nContent-Disposition: form-data; name=\"file\"; filename=\"a.xyz\"\r\n\r\n0 0 0\n"
        )
    };
    // Stalled: part of the body, then nothing.
    let mut c = TcpStream::connect(addr_of(&s)).await.unwrap();
    c.write_all(upload_head(10_000).as_bytes()).await.unwrap();
    let (got, took) = read_until_closed(&mut c, Duration::from_secs(6)).await;
    assert!(got.starts_with("HTTP/1.1 408"), "{got}");
    assert!(got.contains("request-timeout"), "{got}");
    assert!(took < Duration::from_secs(3), "answered after {took:?}");
    // Trickled: a byte every 400 ms never pauses a second, but the whole body may take
    // three seconds.
    let mut c = TcpStream::connect(addr_of(&s)).await.unwrap();
    c.write_all(upload_head(10_000).as_bytes()).await.unwrap();
    let (mut read, mut write) = c.into_split();
    let trickle = tokio::spawn(async move {
        for _ in 0..40 {
            tokio::time::sleep(Duration::from_millis(400)).await;
            if write.write_all(b"1").await.is_err() {
                break;
            }
        }
    });
    let started = Instant::now();
    let mut got = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(10), read.read_to_end(&mut got)).await;
    let took = started.elapsed();
    let got = String::from_utf8_lossy(&got);
    assert!(got.starts_with("HTTP/1.1 408"), "{got}");
    assert!(
        took >= Duration::from_millis(2500) && took < Duration::from_secs(6),
        "answered after {took:?}"
    );
    trickle.abort();
    // Neither left a temporary file.
    let parts = std::fs::read_dir(s.dir.join("blobs/tmp"))
        .unwrap()
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).unwrap())
        .filter(|f| {
            f.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|e| e == "part")
        })
        .count();
    assert_eq!(parts, 0);
}

#[tokio::test]
async fn a_declared_length_over_the_limit_is_refused_before_the_body() {
    let s = TestServer::start().await;
    let mut c = TcpStream::connect(addr_of(&s)).await.unwrap();
    let head = format!(
        "POST /api/v1/objects HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {ADMIN_TOKEN}\r\n\
         Content-Type: multipart/form-data; boundary=b\r\nContent-Length: {}\r\n\r\n",
        600u64 * 1024 * 1024
    );
    c.write_all(head.as_bytes()).await.unwrap();
    // Not one byte of the body is sent: the answer comes anyway, and the connection
    // is closed.
    let (got, took) = read_until_closed(&mut c, Duration::from_secs(5)).await;
    assert!(got.starts_with("HTTP/1.1 413"), "{got}");
    assert!(got.contains("too-large"), "{got}");
    assert!(took < Duration::from_secs(2), "answered after {took:?}");
    // The same on a JSON route.
    let mut c = TcpStream::connect(addr_of(&s)).await.unwrap();
    let head = format!(
        "POST /api/v1/projects HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {ADMIN_TOKEN}\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        600u64 * 1024 * 1024
    );
    c.write_all(head.as_bytes()).await.unwrap();
    let (got, _) = read_until_closed(&mut c, Duration::from_secs(5)).await;
    assert!(got.starts_with("HTTP/1.1 413"), "{got}");
}

// ---- text limits on create and update ----

#[tokio::test]
async fn every_text_field_is_limited_on_create_and_update() {
    let s = TestServer::start().await;
    let project = s.demo_project().await;
    let objects = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    let object = objects["items"][0]["id"].as_i64().unwrap();
    let set = json_status(
        s.post(
            ADMIN_TOKEN,
            "/grasp-sets",
            &json!({"object_id": object, "method": "manual",
                    "grasps": [{"q": [1, 0, 0, 0], "p": [0, 0, 0.05]}]}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let set_id = set["id"].as_i64().unwrap();
    let grasp = set["grasps"][0]["id"].as_i64().unwrap();
    let annotation = json_status(
        s.post(
            ADMIN_TOKEN,
            "/annotations",
            &json!({"grasp_id": grasp, "label": "good", "comment": "fine"}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let constraint = json_status(
        s.post(
            ADMIN_TOKEN,
            "/constraints",
            &json!({"project_id": project, "axis": [0, 0, 1], "half_angle_deg": 20}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let long_name = "n".repeat(201);
    let long_comment = "c".repeat(10_001);
    let huge_comment = "c".repeat(200_000);
    let cases: Vec<(reqwest::RequestBuilder, &str)> = vec![
        (
            s.patch(
                ADMIN_TOKEN,
                &format!("/annotations/{}", annotation["id"]),
                &json!({"comment": huge_comment}),
            ),
            "PATCH annotation comment",
        ),
        (
            s.post(
                ADMIN_TOKEN,
                "/annotations",
                &json!({"grasp_id": grasp, "label": "bad", "comment": long_comment}),
            ),
            "annotation comment",
        ),
        (
            s.patch(
                ADMIN_TOKEN,
                &format!("/objects/{object}"),
                &json!({"name": long_name}),
            ),
            "PATCH object name",
        ),
        (
            s.post(
                ADMIN_TOKEN,
                "/grasp-sets",
                &json!({"object_id": object, "method": "manual", "name": long_name}),
            ),
            "grasp set name",
        ),
        (
            s.patch(
                ADMIN_TOKEN,
                &format!("/grasp-sets/{set_id}"),
                &json!({"name": long_name}),
            ),
            "PATCH grasp set name",
        ),
        (
            s.patch(
                ADMIN_TOKEN,
                &format!("/grasp-sets/{set_id}"),
                &json!({"params": {"note": "p".repeat(70_000)}}),
            ),
            "PATCH grasp set params",
        ),
        (
            s.post(
                ADMIN_TOKEN,
                "/constraints",
                &json!({"project_id": project, "name": long_name, "axis": [0, 0, 1],
                        "half_angle_deg": 20}),
            ),
            "constraint name",
        ),
        (
            s.patch(
                ADMIN_TOKEN,
                &format!("/constraints/{}", constraint["id"]),
                &json!({"name": long_name}),
            ),
            "PATCH constraint name",
        ),
        (
            s.post(
                ADMIN_TOKEN,
                "/projects",
                &json!({"name": "p", "description": "d".repeat(4_001)}),
            ),
            "project description",
        ),
        (
            s.post(ADMIN_TOKEN, "/tokens", &json!({"name": long_name})),
            "token name",
        ),
        (
            s.post(
                ADMIN_TOKEN,
                "/reviews",
                &json!({"grasp_set_id": set_id, "state": "rejected", "verdict": "disagree",
                        "comment": long_comment}),
            ),
            "review comment",
        ),
        (
            s.patch(
                ADMIN_TOKEN,
                &format!("/objects/{object}"),
                &json!({"name": "two\nlines"}),
            ),
            "a name with a line break",
        ),
    ];
    for (req, what) in cases {
        let r = req.send().await.unwrap();
        let got = r.status();
        let text = r.text().await.unwrap();
        assert_eq!(got, StatusCode::UNPROCESSABLE_ENTITY, "{what}: {text}");
        assert!(
            text.contains("at most") || text.contains("control character"),
            "{what}: {text}"
        );
    }
    // An upload's name too (a multipart field).
    let form = reqwest::multipart::Form::new()
        .text("name", "n".repeat(201))
        .part(
            "file",
            reqwest::multipart::Part::bytes(cube_xyz()).file_name("cube.xyz"),
        );
    let r = s
        .client
        .post(s.url("/objects"))
        .bearer_auth(ADMIN_TOKEN)
        .multipart(form)
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNPROCESSABLE_ENTITY).await;
    // Nothing was changed by the refused updates; the limits themselves pass.
    let a = json_ok(
        s.get(ADMIN_TOKEN, &format!("/annotations/{}", annotation["id"]))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(a["comment"], "fine");
    let r = s
        .patch(
            ADMIN_TOKEN,
            &format!("/annotations/{}", annotation["id"]),
            &json!({"comment": "c".repeat(10_000)}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
}

// ---- login throttling, login CSRF, a safe `next` ----

#[tokio::test]
async fn failed_logins_for_one_user_are_held_back_with_retry_after() {
    let s = TestServer::start().await;
    for _ in 0..6 {
        let r = login(&s, "wrong-password", "admin").await;
        problem(r, StatusCode::UNAUTHORIZED).await;
    }
    // Held back now, even with the right password, before it is checked.
    let r = login(&s, ADMIN_PASSWORD, "admin").await;
    let wait: u64 = r.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    let p = problem(r, StatusCode::TOO_MANY_REQUESTS).await;
    assert_eq!(p["type"], "urn:capgrasp:problem:too-many-requests");
    assert!((1..=2).contains(&wait), "Retry-After {wait}");
    // The same for the dashboards' form.
    let (_, cookie, token) = login_form(&s, "").await;
    let r = s
        .client
        .post(format!("{}/dash/login", s.base))
        .header("cookie", &cookie)
        .form(&[
            ("username", "admin"),
            ("password", ADMIN_PASSWORD),
            ("login_csrf", &token),
        ])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(r.headers().contains_key("retry-after"));
    // Another user is not held back by admin's failures.
    s.user("other", None).await;
    assert_eq!(
        login(&s, "password-of-user", "other").await.status(),
        StatusCode::OK
    );
    // After the wait, the right password works and clears the count.
    tokio::time::sleep(Duration::from_secs(wait) + Duration::from_millis(100)).await;
    assert_eq!(
        login(&s, ADMIN_PASSWORD, "admin").await.status(),
        StatusCode::OK
    );
    assert_eq!(
        login(&s, "wrong-password", "admin").await.status(),
        StatusCode::UNAUTHORIZED
    );
}

#[tokio::test]
async fn failed_logins_from_one_address_are_held_back_for_every_name() {
    let s = TestServer::start().await;
    // Guessing many names from one address (each name fails only once).
    for i in 0..21 {
        let r = login(&s, "guess", &format!("nobody{i}")).await;
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "attempt {i}");
    }
    let r = login(&s, ADMIN_PASSWORD, "admin").await;
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(r.headers().contains_key("retry-after"));
}

/// The sign-in form's cookie and token.
async fn login_form(s: &TestServer, query: &str) -> (reqwest::Response, String, String) {
    let r = s
        .client
        .get(format!("{}/dash/login{query}", s.base))
        .send()
        .await
        .unwrap();
    let cookie = r
        .headers()
        .get_all("set-cookie")
        .iter()
        .map(|v| v.to_str().unwrap().split(';').next().unwrap().to_string())
        .find(|c| c.starts_with("capgrasp_login_csrf="))
        .expect("the login page sets its CSRF cookie");
    let token = cookie.split_once('=').unwrap().1.to_string();
    (r, cookie, token)
}

#[tokio::test]
async fn the_dashboard_login_needs_its_csrf_token_and_follows_only_safe_next_paths() {
    let mut s = TestServer::start().await;
    s.client = no_redirects();
    // A form posted from another site has neither the cookie nor the token.
    let r = s
        .client
        .post(format!("{}/dash/login", s.base))
        .form(&[("username", "admin"), ("password", ADMIN_PASSWORD)])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    assert!(
        !r.headers()
            .get_all("set-cookie")
            .iter()
            .any(|c| c.to_str().unwrap().starts_with("capgrasp_session=")),
        "no session for a forged sign-in"
    );
    // The page's token is in the form and in the cookie.
    let (page, cookie, token) = login_form(&s, "?next=/dash%0d%0aSet-Cookie:%20x=1").await;
    assert_eq!(page.status(), StatusCode::OK);
    let html = page.text().await.unwrap();
    assert!(html.contains(&format!(r#"name="login_csrf" value="{token}""#)));
    assert!(
        html.contains(r#"name="next" value="/dash/methods""#),
        "{html}"
    );
    // A token that is not the cookie's.
    let r = s
        .client
        .post(format!("{}/dash/login", s.base))
        .header("cookie", &cookie)
        .form(&[
            ("username", "admin"),
            ("password", ADMIN_PASSWORD),
            ("login_csrf", &"0".repeat(64)),
        ])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    // Unsafe `next` values end on the methods page (a CR/LF one gave 500 before).
    for next in [
        "/dash\r\nSet-Cookie: x=1",
        "/dash/runs\n",
        "https://evil.example/",
        "//evil.example/dash",
        "/dash\\@evil.example",
        "/dashboard",
        "/dash/r\u{e9}view",
    ] {
        let r = s
            .client
            .post(format!("{}/dash/login", s.base))
            .header("cookie", &cookie)
            .form(&[
                ("username", "admin"),
                ("password", ADMIN_PASSWORD),
                ("login_csrf", &token),
                ("next", next),
            ])
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::SEE_OTHER, "next {next:?}");
        assert_eq!(r.headers()["location"], "/dash/methods", "next {next:?}");
    }
    // A safe one is followed.
    let r = s
        .client
        .post(format!("{}/dash/login", s.base))
        .header("cookie", &cookie)
        .form(&[
            ("username", "admin"),
            ("password", ADMIN_PASSWORD),
            ("login_csrf", &token),
            ("next", "/dash/runs?project=1"),
        ])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(r.headers()["location"], "/dash/runs?project=1");
}

// ---- headers, token use, the database file, durability, foreign filters ----

#[tokio::test]
async fn html_gets_a_content_security_policy_and_no_framing_and_all_gets_nosniff() {
    let s = TestServer::start().await;
    for path in ["/dash/login", "/api/docs", "/"] {
        let r = s
            .client
            .get(format!("{}{path}", s.base))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        let h = r.headers();
        let csp = h["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("frame-ancestors 'none'"), "{path}: {csp}");
        assert!(csp.contains("script-src 'self'"), "{path}: {csp}");
        assert!(!csp.contains("'unsafe-inline'") || !path.starts_with("/dash"));
        assert_eq!(h["x-frame-options"], "DENY", "{path}");
        assert_eq!(h["x-content-type-options"], "nosniff", "{path}");
        // No inline script is left for the policy to block.
        let html = r.text().await.unwrap();
        assert!(!html.contains("<script>"), "{path} has an inline script");
    }
    let js = s
        .client
        .get(format!("{}/api/docs.js", s.base))
        .send()
        .await
        .unwrap();
    assert_eq!(js.status(), StatusCode::OK);
    assert!(js.text().await.unwrap().contains("openapi.json"));
    let r = s.get(ADMIN_TOKEN, "/health").send().await.unwrap();
    assert_eq!(r.headers()["x-content-type-options"], "nosniff");
    assert!(r.headers().get("content-security-policy").is_none());
}

#[tokio::test]
async fn tokens_record_when_they_were_last_used() {
    let s = TestServer::start().await;
    let token = s.user("tess", None).await;
    let mine = json_ok(s.get(&token, "/tokens").send().await.unwrap()).await;
    let used = mine[0]["last_used_at"]
        .as_str()
        .expect("last_used_at is set")
        .to_string();
    // Within a minute the stored time is not rewritten on every request.
    let again = json_ok(s.get(&token, "/tokens").send().await.unwrap()).await;
    assert_eq!(again[0]["last_used_at"], used.as_str());
}

#[cfg(unix)]
#[tokio::test]
async fn the_database_file_is_private_and_durability_is_chosen() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let mut s = start_with(tmp.path(), |_| {}).await;
    for file in ["capgrasp.db", "capgrasp.db-wal", "capgrasp.db-shm"] {
        let mode = std::fs::metadata(tmp.path().join(file))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600, "{file} is {:o}", mode & 0o777);
    }
    let sync: i64 = sqlx::query_scalar("PRAGMA synchronous")
        .fetch_one(&s.server.as_ref().unwrap().state.db)
        .await
        .unwrap();
    assert_eq!(sync, 1, "NORMAL by default");
    s.stop().await;
    let mut s = start_with(tmp.path(), |c| {
        c.durability = capgrasp_store::Durability::Full;
    })
    .await;
    let sync: i64 = sqlx::query_scalar("PRAGMA synchronous")
        .fetch_one(&s.server.as_ref().unwrap().state.db)
        .await
        .unwrap();
    assert_eq!(sync, 2, "FULL when asked");
    s.stop().await;
}

#[tokio::test]
async fn listings_filtered_by_another_projects_ids_answer_404() {
    let s = TestServer::start().await;
    let demo = s.demo_project().await;
    let other = json_status(
        s.post(ADMIN_TOKEN, "/projects", &json!({"name": "B"}))
            .send()
            .await
            .unwrap(),
        StatusCode::CREATED,
    )
    .await["id"]
        .as_i64()
        .unwrap();
    let objects = json_ok(s.get(ADMIN_TOKEN, "/objects").send().await.unwrap()).await;
    let object = objects["items"][0]["id"].as_i64().unwrap();
    let set = json_status(
        s.post(
            ADMIN_TOKEN,
            "/grasp-sets",
            &json!({"object_id": object, "method": "manual",
                    "grasps": [{"q": [1, 0, 0, 0], "p": [0, 0, 0.05]}]}),
        )
        .send()
        .await
        .unwrap(),
        StatusCode::CREATED,
    )
    .await;
    let set_id = set["id"].as_i64().unwrap();
    // A member of project B only.
    let bea = s.user("bea", Some((other, "admin"))).await;
    for path in [
        format!("/grasp-sets?project_id={demo}"),
        format!("/grasp-sets?object_id={object}"),
        format!("/annotations?project_id={demo}"),
        format!("/annotations?grasp_set_id={set_id}"),
        format!("/constraints?project_id={demo}"),
        format!("/constraints?object_id={object}"),
        format!("/reviews?project_id={demo}"),
        format!("/reviews?grasp_set_id={set_id}"),
        "/grasp-sets?project_id=999999".to_string(),
    ] {
        problem(
            s.get(&bea, &path).send().await.unwrap(),
            StatusCode::NOT_FOUND,
        )
        .await;
    }
    // Her own project and no filter are fine.
    let own = json_ok(
        s.get(&bea, &format!("/grasp-sets?project_id={other}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(own["items"].as_array().unwrap().len(), 0);
    let all = json_ok(s.get(&bea, "/grasp-sets").send().await.unwrap()).await;
    assert_eq!(all["items"].as_array().unwrap().len(), 0);
    let admin = json_ok(
        s.get(ADMIN_TOKEN, &format!("/grasp-sets?project_id={demo}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(admin["items"].as_array().unwrap().len(), 1);
}
