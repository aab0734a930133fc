//! Load benchmark of the REST API: 64 concurrent clients on loopback against a running
//! `capgrasp serve`, reporting requests/s, p50/p99 latency and errors for object
//! listing and grasp-set reads, and the server's peak RSS.
//!
//! ```text
//! CAPGRASP_ADMIN_TOKEN=bench-token capgrasp serve --data-dir /tmp/cg-bench --workers 0 &
//! cargo run --release -p capgrasp-server --example load_bench -- \
//!     --url http://127.0.0.1:8080 --token bench-token --server-pid $!
//! ```

use std::time::{Duration, Instant};

use serde_json::{Value, json};

struct Args {
    url: String,
    token: String,
    clients: usize,
    seconds: u64,
    server_pid: Option<u32>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        url: "http://127.0.0.1:8080".into(),
        token: std::env::var("CAPGRASP_ADMIN_TOKEN").unwrap_or_default(),
        clients: 64,
        seconds: 10,
        server_pid: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--url" => args.url = value()?,
            "--token" => args.token = value()?,
            "--clients" => {
                args.clients = value()?.parse().map_err(|e| format!("--clients: {e}"))?
            }
            "--seconds" => {
                args.seconds = value()?.parse().map_err(|e| format!("--seconds: {e}"))?
            }
            "--server-pid" => {
                args.server_pid = Some(value()?.parse().map_err(|e| format!("--server-pid: {e}"))?)
            }
            other => return Err(format!("unknown flag {other}")),
        }
    }
    if args.token.is_empty() {
        return Err("give --token (or CAPGRASP_ADMIN_TOKEN)".into());
    }
    Ok(args)
}

/// Objects and a 200-grasp set to read; returns the grasp set's id.
async fn seed(client: &reqwest::Client, args: &Args) -> Result<i64, String> {
    let api = |p: &str| format!("{}/api/v1{p}", args.url);
    let projects: Value = client
        .get(api("/projects"))
        .bearer_auth(&args.token)
        .send()
        .await
        .map_err(|e| e.to_string())?
        .json()
        .await
        .map_err(|e| e.to_string())?;
    let project = projects["items"][0]["id"].as_i64().ok_or("no project")?;
    let mut object = None;
    for i in 0..100 {
        let xyz: String = (0..64)
            .map(|k| {
                format!(
                    "{} {} {}\n",
                    (k % 4) as f64 * 0.01,
                    (k / 4 % 4) as f64 * 0.01,
                    (k / 16) as f64 * 0.01 + i as f64 * 1e-4
                )
            })
            .collect();
        let form = reqwest::multipart::Form::new()
            .text("project", project.to_string())
            .part(
                "file",
                reqwest::multipart::Part::bytes(xyz.into_bytes())
                    .file_name(format!("cloud-{i}.xyz")),
            );
        let r: Value = client
            .post(api("/objects"))
            .bearer_auth(&args.token)
            .multipart(form)
            .send()
            .await
            .map_err(|e| e.to_string())?
            .json()
            .await
            .map_err(|e| e.to_string())?;
        object = Some(
            r["id"]
                .as_i64()
                .ok_or_else(|| format!("upload failed: {r}"))?,
        );
    }
    let object = object.ok_or("no upload")?;
    let grasps: Vec<Value> = (0..200)
        .map(|i| {
            let a = i as f64 * 0.1;
            json!({"q": [(a / 2.0).cos(), (a / 2.0).sin(), 0.0, 0.0], "p": [0.0, 0.0, 0.1 + i as f64 * 1e-4], "score": (i % 100) as f64 / 100.0})
        })
        .collect();
    let set: Value = client
        .post(api("/grasp-sets"))
        .bearer_auth(&args.token)
        .json(&json!({"object_id": object, "method": "manual", "grasps": grasps}))
        .send()
        .await
        .map_err(|e| e.to_string())?
        .json()
        .await
        .map_err(|e| e.to_string())?;
    set["id"]
        .as_i64()
        .ok_or_else(|| format!("grasp set not created: {set}"))
}

struct Outcome {
    latencies: Vec<Duration>,
    errors: u64,
    elapsed: Duration,
}

async fn hammer(client: &reqwest::Client, args: &Args, path: &str) -> Outcome {
    let url = format!("{}/api/v1{path}", args.url);
    let deadline = Instant::now() + Duration::from_secs(args.seconds);
    let start = Instant::now();
    let tasks: Vec<_> = (0..args.clients)
        .map(|_| {
            let client = client.clone();
            let url = url.clone();
            let token = args.token.clone();
            tokio::spawn(async move {
                let mut lat = Vec::new();
                let mut errors = 0u64;
                while Instant::now() < deadline {
                    let t = Instant::now();
                    match client.get(&url).bearer_auth(&token).send().await {
                        Ok(r) if r.status().is_success() => match r.bytes().await {
                            Ok(_) => lat.push(t.elapsed()),
                            Err(_) => errors += 1,
                        },
                        _ => errors += 1,
                    }
                }
                (lat, errors)
            })
        })
        .collect();
    let mut out = Outcome {
        latencies: Vec::new(),
        errors: 0,
        elapsed: Duration::ZERO,
    };
    for t in tasks {
        let (lat, errors) = t.await.expect("client task");
        out.latencies.extend(lat);
        out.errors += errors;
    }
    out.elapsed = start.elapsed();
    out.latencies.sort();
    out
}

fn report(name: &str, o: &Outcome) -> Value {
    let pct = |p: f64| {
        let i =
            ((o.latencies.len() as f64 * p).ceil() as usize).clamp(1, o.latencies.len().max(1)) - 1;
        o.latencies.get(i).map_or(0.0, |d| d.as_secs_f64() * 1e3)
    };
    let rps = o.latencies.len() as f64 / o.elapsed.as_secs_f64();
    println!(
        "{name:<28} {:>9.0} req/s  p50 {:>7.2} ms  p99 {:>7.2} ms  max {:>7.2} ms  requests {}  errors {}",
        rps,
        pct(0.50),
        pct(0.99),
        pct(1.0),
        o.latencies.len(),
        o.errors
    );
    json!({"name": name, "rps": rps, "p50_ms": pct(0.5), "p99_ms": pct(0.99), "max_ms": pct(1.0),
           "requests": o.latencies.len(), "errors": o.errors})
}

fn peak_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

#[tokio::main]
async fn main() -> std::process::ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(args.clients)
        .build()
        .expect("client");
    let set = match seed(&client, &args).await {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: seeding failed: {e}");
            return std::process::ExitCode::from(1);
        }
    };
    println!(
        "{} clients, {} s per scenario, against {}",
        args.clients, args.seconds, args.url
    );
    let listing = hammer(&client, &args, "/objects?limit=50").await;
    let a = report("GET /objects?limit=50", &listing);
    let reads = hammer(&client, &args, &format!("/grasp-sets/{set}")).await;
    let b = report("GET /grasp-sets/{id} (200)", &reads);
    let rss = args.server_pid.and_then(peak_rss_kib);
    if let Some(kib) = rss {
        println!("server peak RSS: {:.1} MiB", kib as f64 / 1024.0);
    }
    println!(
        "{}",
        json!({"scenarios": [a, b], "server_peak_rss_kib": rss})
    );
    if listing.errors + reads.errors > 0 {
        return std::process::ExitCode::from(1);
    }
    std::process::ExitCode::SUCCESS
}
