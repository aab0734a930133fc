//! The `capgrasp` binary: `token create` and `serve` with a graceful SIGTERM that lets
//! an in-flight upload finish; and the Python example client against a live server.

mod api_common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use api_common::*;
use reqwest::StatusCode;
use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_capgrasp");

#[tokio::test]
async fn token_create_makes_a_working_token() {
    let tmp = tempfile::tempdir().unwrap();
    // Initialise the database the way the server does, then add a token from the CLI.
    let mut s = TestServer::start_in(tmp.path()).await;
    s.stop().await;
    let out = Command::new(BIN)
        .args([
            "--json",
            "token",
            "create",
            "--user",
            "carol",
            "--name",
            "ci",
            "--data-dir",
        ])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["user"], "carol");
    assert_eq!(v["user_created"], true);
    let token = v["token"].as_str().unwrap().to_string();

    let bad = Command::new(BIN)
        .args([
            "token",
            "create",
            "--user",
            "no spaces please",
            "--data-dir",
        ])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("username"));

    let mut s = TestServer::start_in(tmp.path()).await;
    let me = json_ok(s.get(&token, "/auth/me").send().await.unwrap()).await;
    assert_eq!(me["user"]["username"], "carol");
    // Carol belongs to no project yet: she sees nothing.
    let objs = json_ok(s.get(&token, "/objects").send().await.unwrap()).await;
    assert_eq!(objs["items"].as_array().unwrap().len(), 0);
    s.stop().await;
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

async fn wait_healthy(base: &str) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        if let Ok(r) = reqwest::get(format!("{base}/api/v1/health")).await
            && r.status() == StatusCode::OK
        {
            return;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("the server did not come up");
}

#[tokio::test]
async fn sigterm_finishes_in_flight_requests_then_exits() {
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let mut child = Command::new(BIN)
        .args([
            "serve",
            "--workers",
            "0",
            "--bind",
            &format!("127.0.0.1:{port}"),
            "--data-dir",
        ])
        .arg(tmp.path())
        .env("CAPGRASP_ADMIN_TOKEN", ADMIN_TOKEN)
        .env_remove("CAPGRASP_ADMIN_PASSWORD")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let base = format!("http://127.0.0.1:{port}");
    wait_healthy(&base).await;

    // An upload whose body arrives slowly: SIGTERM lands while it is in flight.
    let body = cube_xyz();
    let (head, tail) = body.split_at(body.len() / 2);
    let (head, tail) = (head.to_vec(), tail.to_vec());
    let stream = futures::stream::unfold(0, move |step| {
        let (head, tail) = (head.clone(), tail.clone());
        async move {
            match step {
                0 => Some((Ok::<_, std::io::Error>(head), 1)),
                1 => {
                    tokio::time::sleep(Duration::from_millis(800)).await;
                    Some((Ok(tail), 2))
                }
                _ => None,
            }
        }
    });
    let part =
        reqwest::multipart::Part::stream(reqwest::Body::wrap_stream(stream)).file_name("slow.xyz");
    let form = reqwest::multipart::Form::new().part("file", part);
    let client = reqwest::Client::new();
    let upload = tokio::spawn(
        client
            .post(format!("{base}/api/v1/objects"))
            .bearer_auth(ADMIN_TOKEN)
            .multipart(form)
            .send(),
    );
    tokio::time::sleep(Duration::from_millis(300)).await;
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let res = upload
        .await
        .unwrap()
        .expect("the in-flight upload is answered");
    assert_eq!(
        res.status(),
        StatusCode::CREATED,
        "{}",
        res.text().await.unwrap()
    );

    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the server did not exit after SIGTERM"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(status.success(), "exit {status:?}: {stderr}");
    // The first start printed the generated admin password once.
    assert!(
        stderr.contains("created user 'admin' with password"),
        "{stderr}"
    );
    // New connections are refused after shutdown.
    assert!(reqwest::get(format!("{base}/api/v1/health")).await.is_err());
}

#[tokio::test]
async fn python_example_client_uploads_waits_and_downloads() {
    if Command::new("python3").arg("--version").output().is_err() {
        panic!("python3 is needed for the example client's test");
    }
    let s = TestServer::start().await;
    let scan = s.dir.join("blob.obj");
    std::fs::write(&scan, blob_obj()).unwrap();
    let out_dir = s.dir.join("downloads");
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/capgrasp_client.py"
    );
    let base = s.base.clone();
    let out_dir2 = out_dir.clone();
    // The real flow: upload, sample with the analytic antipodal method in a cone, follow
    // the SSE stream, download the grasp set.
    let payload = r#"{"method": "antipodal", "n": 20, "constraint": {"axis": [0, 0, 1], "half_angle_deg": 90}}"#;
    let out = tokio::task::spawn_blocking(move || {
        Command::new("python3")
            .arg(script)
            .arg(&scan)
            .args([
                "--scale",
                "0.015",
                "--url",
                &base,
                "--token",
                ADMIN_TOKEN,
                "--payload",
                payload,
                "--out",
            ])
            .arg(&out_dir2)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("uploaded object"), "{stdout}");
    assert!(stdout.contains("(sample)"), "{stdout}");
    assert!(stdout.contains("succeeded"), "{stdout}");
    let mut names: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 3, "{names:?}");
    let csv = names.iter().find(|n| n.ends_with(".csv")).unwrap();
    let csv = std::fs::read_to_string(out_dir.join(csv)).unwrap();
    assert!(csv.lines().count() > 1, "the grasp set has grasps: {csv}");
    assert!(csv.lines().skip(1).all(|l| l.contains(",antipodal,")));
    let cloud = names.iter().find(|n| n.ends_with(".f32")).unwrap();
    assert_eq!(std::fs::read(out_dir.join(cloud)).unwrap().len() % 12, 0);

    // Problems surface as a clear error and exit code 2.
    let broken = s.dir.join("broken.ply");
    std::fs::write(
        &broken,
        b"ply\nformat ascii 1.0\nelement vertex 2\nend_header\n",
    )
    .unwrap();
    let base = s.base.clone();
    let out = tokio::task::spawn_blocking(move || {
        Command::new("python3")
            .arg(script)
            .arg(&broken)
            .args(["--url", &base, "--token", ADMIN_TOKEN])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("HTTP 422"));
}
