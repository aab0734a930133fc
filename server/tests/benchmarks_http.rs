//! Benchmark runs over real HTTP: a `benchmark` job on a tiny dataset generated in the
//! server's data folder, its registered run read back through `/api/v1/benchmark-runs`
//! (list, summary, CSV export) with the numbers the job stored; `capgrasp bench import`
//! of the job's results folder registering the same numbers; other projects' runs are
//! 404; bad benchmark payloads are 422 at enqueue.

mod api_common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use api_common::*;
use capgrasp_dataset::{ObjectSource, Recipe};
use capgrasp_models::task::Silent;
use reqwest::StatusCode;
use serde_json::{Value, json};

const BIN: &str = env!("CARGO_BIN_EXE_capgrasp");

/// Two held-out procedural objects, few grasps, one small view, as dataset `name` of
/// `project` (`<data>/projects/<project>/datasets/<name>`).
fn tiny_dataset(data_dir: &Path, project: i64, name: &str) {
    let mut r = Recipe {
        seed: 4,
        train: vec![],
        held_out: vec![ObjectSource::Procedural { count: 2 }],
        grasps_per_object: 48,
        views_per_object: 1,
        physics_fraction: 0.0,
        ..Recipe::default()
    };
    r.camera.points = 256;
    let dir = data_dir.join(format!("projects/{project}/datasets/{name}"));
    capgrasp_dataset::generate(&r, &dir, &Silent).unwrap();
}

async fn wait_job(s: &TestServer, id: &str) -> Value {
    let start = Instant::now();
    loop {
        let job = json_ok(
            s.get(ADMIN_TOKEN, &format!("/jobs/{id}"))
                .send()
                .await
                .unwrap(),
        )
        .await;
        let status = job["status"].as_str().unwrap().to_string();
        if ["succeeded", "failed", "cancelled", "dead"].contains(&status.as_str()) {
            return job;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "{job:#}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The text of an HTML fragment (tags dropped).
fn strip_tags(html: &str) -> String {
    let mut out = String::new();
    let mut in_tag = false;
    for c in html.chars() {
        match c {
            '<' => in_tag = true,
            '>' => in_tag = false,
            c if !in_tag => out.push(c),
            _ => {}
        }
    }
    out
}

fn csv_rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_benchmark_job_lands_in_the_api_and_exports_as_csv() {
    let mut s = TestServer::start().await;
    let project = s.demo_project().await;
    tiny_dataset(&s.dir, project, "tiny");
    let r = s
        .post(
            ADMIN_TOKEN,
            "/jobs",
            &json!({"kind": "benchmark", "project_id": project, "dataset": "tiny",
                    "methods": ["antipodal"], "alphas": [45, 90], "grasps_per_sector": 3,
                    "cloud": "surface", "stage": "analytic", "seed": 1, "name": "tiny"}),
        )
        .send()
        .await
        .unwrap();
    let job = json_status(r, StatusCode::ACCEPTED).await;
    let job_id = job["id"].as_str().unwrap().to_string();
    let done = wait_job(&s, &job_id).await;
    assert_eq!(done["status"], "succeeded", "{done:#}");
    let run_id = done["result"]["benchmark_run_id"].as_i64().unwrap();

    // The list shows it, newest first, with its job.
    let list = json_ok(s.get(ADMIN_TOKEN, "/benchmark-runs").send().await.unwrap()).await;
    let first = &list["items"][0];
    assert_eq!(first["id"], run_id);
    assert_eq!(first["job_id"], job_id.as_str());
    assert_eq!(first["project_id"], project);
    assert_eq!(first["objects"], 2);

    // The summary's Table I is the job's aggregate (its result carries the runner's table).
    let summary = json_ok(
        s.get(ADMIN_TOKEN, &format!("/benchmark-runs/{run_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(summary["name"], "tiny");
    let runner_table = done["result"]["table"].as_array().unwrap();
    let table = summary["table"].as_array().unwrap();
    let with_auc: Vec<&Value> = runner_table
        .iter()
        .filter(|r| !r["auc"].is_null())
        .collect();
    assert!(!with_auc.is_empty());
    assert_eq!(table.len(), with_auc.len());
    for row in with_auc {
        let stored = table
            .iter()
            .find(|t| t["method"] == row["method"] && t["alpha_deg"] == row["alpha_deg"])
            .unwrap();
        assert_eq!(stored["auc"], row["auc"]);
        assert_eq!(stored["kept_ratio"], row["kept_ratio"]);
        assert_eq!(stored["success_rate"], row["success_rate"]);
        assert_eq!(stored["grasps"], row["grasps"]);
    }
    assert_eq!(
        summary["export_csv"],
        format!("/api/v1/benchmark-runs/{run_id}/export.csv")
    );

    // CSV: the documented header, one row per object x method x alpha x sector.
    let r = s
        .get(ADMIN_TOKEN, &format!("/benchmark-runs/{run_id}/export.csv"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );
    let rows = csv_rows(&r.text().await.unwrap());
    assert_eq!(
        rows[0].join(","),
        "run_id,object,method,alpha_deg,sector,grasps,kept,successes,kept_fraction,success_rate,auc,sampling_time_s"
    );
    assert_eq!(rows.len() - 1, 2 * 2 * 32);
    // Per-object successes in the CSV sum to the summary's Table II.
    for o in summary["per_object"].as_array().unwrap() {
        let sum: i64 = rows[1..]
            .iter()
            .filter(|r| r[1] == o["object"].as_str().unwrap())
            .map(|r| r[7].parse::<i64>().unwrap())
            .sum();
        assert_eq!(sum, o["successes"].as_i64().unwrap());
    }
    // Grasp totals per alpha equal Table I's.
    for t in table {
        let alpha = t["alpha_deg"].as_f64().unwrap();
        let grasps: i64 = rows[1..]
            .iter()
            .filter(|r| r[3].parse::<f64>().unwrap() == alpha)
            .map(|r| r[5].parse::<i64>().unwrap())
            .sum();
        assert_eq!(grasps, t["grasps"].as_i64().unwrap());
    }

    // `capgrasp bench import` of the job's folder registers the same numbers.
    let folder = s.dir.join("benchmarks").join(&job_id);
    let db = format!("sqlite://{}", s.dir.join("capgrasp.db").display());
    let out = Command::new(BIN)
        .args(["--json", "bench", "import"])
        .arg(&folder)
        .args(["--name", "imported", "--project", "Demo", "--database", &db])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let imported: Value = serde_json::from_slice(&out.stdout).unwrap();
    let imported_id = imported["benchmark_run_id"].as_i64().unwrap();
    assert_ne!(imported_id, run_id);
    let again = json_ok(
        s.get(ADMIN_TOKEN, &format!("/benchmark-runs/{imported_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(again["name"], "imported");
    assert_eq!(again["table"], summary["table"]);
    assert_eq!(again["per_object"], summary["per_object"]);

    // The dashboards show the job's run with the stored numbers.
    let page = |path: String| {
        let s = &s;
        async move {
            let r = s
                .client
                .get(format!("{}{path}", s.base))
                .bearer_auth(ADMIN_TOKEN)
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), StatusCode::OK, "{path}");
            r.text().await.unwrap()
        }
    };
    let html = page(format!("/dash/methods?run={run_id}")).await;
    for t in table {
        let attrs = format!(
            r#"data-method="{}" data-alpha="{}""#,
            t["method"].as_str().unwrap(),
            t["alpha_deg"].as_f64().unwrap()
        );
        let at = html
            .find(&attrs)
            .unwrap_or_else(|| panic!("no cell {attrs}"));
        let cell = &html[at..at + html[at..].find("</td>").unwrap()];
        let shown = format!(
            "{:.3} / {:.1}%",
            t["auc"].as_f64().unwrap(),
            t["kept_ratio"].as_f64().unwrap() * 100.0
        );
        let text = strip_tags(&cell[cell.find('>').unwrap() + 1..]);
        assert_eq!(text.trim(), shown, "{attrs}");
    }
    assert!(html.contains(&format!(r#"<code data-testid="run-job">{job_id}</code>"#)));
    assert!(html.contains(&format!(
        r#"href="/api/v1/benchmark-runs/{run_id}/export.csv" data-testid="run-export""#
    )));
    let runs = page("/dash/runs".into()).await;
    assert!(runs.contains(&format!(r#"title="{job_id}""#)));
    assert!(runs.contains(r#"data-testid="bench-csv""#));
    let listed = page(format!("/dash/runs/benchmarks.csv?project={project}")).await;
    let listed = csv_rows(&listed);
    assert_eq!(listed[0][..4], ["id", "name", "project", "job_id"]);
    let job_row = listed
        .iter()
        .find(|r| r[0] == run_id.to_string())
        .expect("the job's run in the CSV");
    assert_eq!(job_row[3], job_id);
    assert!(listed.iter().any(|r| r[0] == imported_id.to_string()));
    // Side by side: the job's run and its import agree on every Table I cell.
    let cmp = page(format!(
        "/dash/runs/compare.csv?kind=benchmark&a={run_id}&b={imported_id}"
    ))
    .await;
    let cmp = csv_rows(&cmp);
    for t in table {
        let label = format!(
            "{} α = {}° (AUC / kept)",
            t["method"].as_str().unwrap(),
            t["alpha_deg"].as_f64().unwrap()
        );
        let row = cmp.iter().find(|r| r[0] == label).expect(&label);
        let shown = format!(
            "{:.3} / {:.1}%",
            t["auc"].as_f64().unwrap(),
            t["kept_ratio"].as_f64().unwrap() * 100.0
        );
        assert_eq!(
            (row[1].as_str(), row[2].as_str(), row[3].as_str()),
            (shown.as_str(), shown.as_str(), "false")
        );
    }

    // ...and its page plots both runs' curves at the smallest shared alpha, AUC in the legend.
    let html = page(format!(
        "/dash/runs/compare?kind=benchmark&a={run_id}&b={imported_id}"
    ))
    .await;
    let first = table
        .iter()
        .min_by(|x, y| {
            x["alpha_deg"]
                .as_f64()
                .unwrap()
                .total_cmp(&y["alpha_deg"].as_f64().unwrap())
        })
        .unwrap();
    let auc = format!("{:.3}", first["auc"].as_f64().unwrap());
    assert!(html.contains("compare-plot"), "no plot");
    for (tag, id) in [("A", run_id), ("B", imported_id)] {
        let legend = format!("{tag} #{id} antipodal (AUC {auc})");
        assert!(html.contains(&legend), "no legend {legend}");
    }

    // Bad input to the import is exit code 2 with a message.
    let out = Command::new(BIN)
        .args(["bench", "import"])
        .arg(s.dir.join("no-such-folder"))
        .args(["--database", &db])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a benchmark results folder"));
    let out = Command::new(BIN)
        .args(["bench", "import"])
        .arg(&folder)
        .args(["--project", "nope", "--database", &db])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no project \"nope\""));
    s.stop().await;
}

fn registered_run(project: i64, name: &str) -> Value {
    json!({"project_id": project, "name": name,
           "metrics": [{"method": "antipodal", "alpha_deg": 30.0, "auc": 0.25, "kept_ratio": 1.0,
                        "success_rate": 0.5, "grasps": 8}],
           "results": [{"object": "mug, large", "method": "antipodal", "alpha_deg": 30.0,
                        "sector": 3, "grasps": 8, "kept": 6, "successes": 4, "auc": 0.25,
                        "sampling_time_s": 0.5}]})
}

async fn register(s: &TestServer, token: &str, body: &Value) -> i64 {
    let r = s
        .client
        .post(format!("{}/dash/benchmark-runs", s.base))
        .bearer_auth(token)
        .json(body)
        .send()
        .await
        .unwrap();
    json_status(r, StatusCode::CREATED).await["id"]
        .as_i64()
        .unwrap()
}

#[tokio::test]
async fn runs_are_paged_scoped_to_projects_and_documented() {
    let mut s = TestServer::start().await;
    let demo = s.demo_project().await;
    let viewer = s.user("vera", Some((demo, "viewer"))).await;
    let outsider = s.user("otto", None).await;
    let ids = [
        register(&s, ADMIN_TOKEN, &registered_run(demo, "one")).await,
        register(&s, ADMIN_TOKEN, &registered_run(demo, "two")).await,
        register(&s, ADMIN_TOKEN, &registered_run(demo, "three")).await,
    ];

    // Pages walk every run once, newest first.
    let p1 = json_ok(
        s.get(&viewer, "/benchmark-runs?limit=2")
            .send()
            .await
            .unwrap(),
    )
    .await;
    let cursor = p1["next_cursor"].as_str().unwrap().to_string();
    let p2 = json_ok(
        s.get(&viewer, &format!("/benchmark-runs?limit=2&cursor={cursor}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let seen: Vec<i64> = p1["items"]
        .as_array()
        .unwrap()
        .iter()
        .chain(p2["items"].as_array().unwrap())
        .map(|r| r["id"].as_i64().unwrap())
        .collect();
    assert_eq!(seen, vec![ids[2], ids[1], ids[0]]);
    assert!(p2.get("next_cursor").is_none());
    problem(
        s.get(&viewer, "/benchmark-runs?limit=0")
            .send()
            .await
            .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;

    // A viewer reads; CSV cells with commas are quoted.
    let summary = json_ok(
        s.get(&viewer, &format!("/benchmark-runs/{}", ids[0]))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(summary["table"][0]["auc"], 0.25);
    let csv = s
        .get(&viewer, &format!("/benchmark-runs/{}/export.csv", ids[0]))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(
        csv.lines().nth(1).unwrap(),
        format!(
            "{},\"mug, large\",antipodal,30,3,8,6,4,0.75,0.5,0.25,0.5",
            ids[0]
        )
    );

    // Another project's runs do not exist for an outsider.
    let listed = json_ok(s.get(&outsider, "/benchmark-runs").send().await.unwrap()).await;
    assert_eq!(listed["items"].as_array().unwrap().len(), 0);
    for path in [
        format!("/benchmark-runs/{}", ids[0]),
        format!("/benchmark-runs/{}/export.csv", ids[0]),
        format!("/benchmark-runs?project_id={demo}"),
        "/benchmark-runs/999999".to_string(),
    ] {
        problem(
            s.get(&outsider, &path).send().await.unwrap(),
            StatusCode::NOT_FOUND,
        )
        .await;
    }
    problem(
        s.client.get(s.url("/benchmark-runs")).send().await.unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;

    // The activity log and the review queue download as CSV; outsiders get 404.
    let dash = |token: &str, path: &str| {
        s.client
            .get(format!("{}{path}", s.base))
            .bearer_auth(token)
            .send()
    };
    let r = dash(&viewer, &format!("/dash/activity.csv?project={demo}"))
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let log = r.text().await.unwrap();
    assert!(log.starts_with("id,created_at,user,action,subject_type,subject_id,detail\n"));
    for id in ids {
        assert!(
            log.lines()
                .any(|l| l.contains(",benchmark_run.created,benchmark_run,")
                    && l.contains(&format!(",benchmark_run,{id},"))),
            "run {id} missing from {log}"
        );
    }
    let r = dash(
        &viewer,
        &format!("/dash/review/queue.csv?project={demo}&state=unreviewed"),
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert!(
        r.text()
            .await
            .unwrap()
            .starts_with("id,review_state,review_reason,")
    );
    for path in [
        format!("/dash/activity.csv?project={demo}"),
        format!("/dash/review/queue.csv?project={demo}"),
        format!(
            "/dash/runs/compare.csv?kind=benchmark&a={}&b={}",
            ids[0], ids[1]
        ),
    ] {
        let r = dash(&outsider, &path).await.unwrap();
        assert_eq!(r.status(), StatusCode::NOT_FOUND, "{path}");
    }

    // The OpenAPI document lists the three operations.
    let spec = json_ok(s.client.get(s.url("/openapi.json")).send().await.unwrap()).await;
    for path in [
        "/api/v1/benchmark-runs",
        "/api/v1/benchmark-runs/{id}",
        "/api/v1/benchmark-runs/{id}/export.csv",
    ] {
        assert!(spec["paths"][path]["get"].is_object(), "{path} missing");
    }
    s.stop().await;
}

#[tokio::test]
async fn bad_benchmark_payloads_are_422_at_enqueue() {
    let mut s = TestServer::start().await;
    let demo = s.demo_project().await;
    // Enqueue validation only looks for the manifest; the job is never run here.
    let data = s.dir.join(format!("projects/{demo}/datasets/tiny"));
    std::fs::create_dir_all(&data).unwrap();
    std::fs::write(data.join("manifest.json"), "{}").unwrap();
    let cases = [
        (
            json!({"dataset": "missing"}),
            "unknown dataset \"missing\"; available: tiny",
        ),
        (json!({"dataset": "../tiny"}), "not a dataset name"),
        (
            json!({"dataset": "tiny", "methods": ["nope"]}),
            "available: antipodal",
        ),
        (
            json!({"dataset": "tiny", "alphas": [0]}),
            "alpha 0 must be in (0, 180]",
        ),
        (
            json!({"dataset": "tiny", "alphas": [30, 30]}),
            "listed twice",
        ),
        (
            json!({"dataset": "tiny", "grasps_per_sector": 0}),
            "grasps per sector",
        ),
        (json!({"dataset": "tiny", "sectors": [32]}), "sector 32"),
        (
            json!({"dataset": "tiny", "objects": 0}),
            "objects must be at least 1",
        ),
        (json!({"dataset": "tiny", "typo": 1}), "unknown field"),
    ];
    for (mut body, expected) in cases {
        body["kind"] = json!("benchmark");
        body["project_id"] = json!(demo);
        let p = problem(
            s.post(ADMIN_TOKEN, "/jobs", &body).send().await.unwrap(),
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains(expected), "{body}: {detail}");
    }
    s.stop().await;
}
