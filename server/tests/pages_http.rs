//! The dashboards over real HTTP: a server on an ephemeral port, pages fetched and
//! their numbers read back out of the HTML; permissions; pagination; CSV and SVG.

use std::time::Duration;

use capgrasp_server::app::{self, Config, RunningServer};
use reqwest::redirect::Policy;
use reqwest::{Client, StatusCode};
use serde_json::{Value, json};

const ADMIN_TOKEN: &str = "pages-test-admin-token-0123456789";
const ADMIN_PASSWORD: &str = "pages-admin-password";

struct Server {
    server: Option<RunningServer>,
    base: String,
    client: Client,
    _tmp: tempfile::TempDir,
}

impl Server {
    async fn start() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let mut c = Config::new(tmp.path());
        c.bind = "127.0.0.1:0".parse().unwrap();
        c.workers = 0;
        c.admin_password = Some(ADMIN_PASSWORD.into());
        c.admin_token = Some(ADMIN_TOKEN.into());
        c.shutdown_grace = Duration::from_secs(5);
        let server = app::start(c).await.expect("server starts");
        let base = format!("http://{}", server.addr);
        Self {
            server: Some(server),
            base,
            client: Client::builder().redirect(Policy::none()).build().unwrap(),
            _tmp: tmp,
        }
    }

    async fn stop(&mut self) {
        if let Some(s) = self.server.take() {
            s.shutdown().await.unwrap();
        }
    }

    async fn api(
        &self,
        token: &str,
        method: reqwest::Method,
        path: &str,
        body: Option<Value>,
    ) -> (StatusCode, Value) {
        let mut r = self
            .client
            .request(method, format!("{}/api/v1{path}", self.base))
            .bearer_auth(token);
        if let Some(b) = body {
            r = r.json(&b);
        }
        let r = r.send().await.unwrap();
        let status = r.status();
        let text = r.text().await.unwrap();
        (status, serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    async fn page(&self, token: &str, path: &str) -> (StatusCode, String) {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .bearer_auth(token)
            .send()
            .await
            .unwrap();
        (r.status(), r.text().await.unwrap())
    }

    async fn demo_project(&self) -> i64 {
        let (_, v) = self
            .api(ADMIN_TOKEN, reqwest::Method::GET, "/projects", None)
            .await;
        v["items"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == "Demo")
            .unwrap()["id"]
            .as_i64()
            .unwrap()
    }

    /// A user with `role` in `project`; returns their API token.
    async fn user(&self, name: &str, project: i64, role: &str) -> String {
        let (s, v) = self
            .api(
                ADMIN_TOKEN,
                reqwest::Method::POST,
                "/users",
                Some(json!({"username": name, "password": "password-of-user"})),
            )
            .await;
        assert_eq!(s, StatusCode::CREATED, "{v}");
        let (s, v) = self
            .api(
                ADMIN_TOKEN,
                reqwest::Method::POST,
                &format!("/projects/{project}/members"),
                Some(json!({"username": name, "role": role})),
            )
            .await;
        assert_eq!(s, StatusCode::OK, "{v}");
        let (s, v) = self
            .api(
                ADMIN_TOKEN,
                reqwest::Method::POST,
                "/tokens",
                Some(json!({"name": "t", "username": name})),
            )
            .await;
        assert_eq!(s, StatusCode::CREATED, "{v}");
        v["token"].as_str().unwrap().to_string()
    }

    /// A grasp set on the demo object under a cone of `alpha` degrees.
    async fn grasp_set(&self, project: i64, method: &str, alpha: f64, outcomes: &[bool]) -> i64 {
        let (_, objs) = self
            .api(
                ADMIN_TOKEN,
                reqwest::Method::GET,
                &format!("/objects?project_id={project}"),
                None,
            )
            .await;
        let obj = objs["items"][0]["id"].as_i64().unwrap();
        let (s, c) = self
            .api(
                ADMIN_TOKEN,
                reqwest::Method::POST,
                "/constraints",
                Some(json!({"object_id": obj, "axis": [0, 0, -1], "half_angle_deg": alpha})),
            )
            .await;
        assert_eq!(s, StatusCode::CREATED, "{c}");
        let grasps: Vec<Value> = outcomes
            .iter()
            .enumerate()
            .map(|(i, ok)| {
                // Alternate approach +z (outside the -z cone) and -z (inside).
                let q = if i % 2 == 0 { json!([0, 1, 0, 0]) } else { json!([1, 0, 0, 0]) };
                json!({"q": q, "p": [0, 0, 0.2], "score": 1.0 - i as f64 * 0.1, "sim_outcome": {"success": ok}})
            })
            .collect();
        let (s, v) = self
            .api(
                ADMIN_TOKEN,
                reqwest::Method::POST,
                "/grasp-sets",
                Some(json!({"object_id": obj, "constraint_id": c["id"], "method": method, "params": {"n": outcomes.len()}, "grasps": grasps})),
            )
            .await;
        assert_eq!(s, StatusCode::CREATED, "{v}");
        v["id"].as_i64().unwrap()
    }
}

/// The text of the first element carrying `attr="value"` up to its closing tag.
fn cell<'a>(html: &'a str, attrs: &str) -> &'a str {
    let at = html
        .find(attrs)
        .unwrap_or_else(|| panic!("no element with {attrs}"));
    let rest = &html[at..];
    let start = rest.find('>').unwrap() + 1;
    let end = rest.find("</td>").unwrap();
    &rest[start..end]
}

/// Undo askama's HTML escaping (it writes `&#38;`, `&#60;`, ...).
fn unescape(s: &str) -> String {
    s.replace("&#60;", "<")
        .replace("&#62;", ">")
        .replace("&#34;", "\"")
        .replace("&#39;", "'")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#38;", "&")
        .replace("&amp;", "&")
}

fn strip_tags(s: &str) -> String {
    let mut out = String::new();
    let mut inside = false;
    for c in s.chars() {
        match c {
            '<' => inside = true,
            '>' => inside = false,
            c if !inside => out.push(c),
            _ => {}
        }
    }
    out
}

fn benchmark(project: i64) -> Value {
    let methods = [
        ("capgrasp-cr", 0.4123, 0.99),
        ("graspnet-filter", 0.2871, 0.31),
    ];
    let mut metrics = Vec::new();
    let mut results = Vec::new();
    for (m, auc, kept) in methods {
        for (k, alpha) in [30.0, 60.0].iter().enumerate() {
            metrics.push(json!({
                "method": m, "alpha_deg": alpha, "auc": auc + k as f64 * 0.01, "kept_ratio": kept,
                "success_rate": 0.5, "grasps": 400, "sampling_time_s": 0.8 + k as f64,
                "curve": [[0.0, 1.0], [0.1, 0.8], [0.3, 0.6]]
            }));
            for (o, obj) in ["mug", "bowl"].iter().enumerate() {
                results.push(json!({
                    "object": obj, "method": m, "alpha_deg": alpha, "sector": 0, "grasps": 100,
                    "kept": 90, "successes": if m == "capgrasp-cr" { 60 + o as i64 } else { 20 }
                }));
            }
        }
    }
    json!({"project_id": project, "name": "nightly", "config": {"seed": 7, "weights": "w.safetensors"},
           "duration_s": 125.0, "metrics": metrics, "results": results})
}

#[tokio::test]
async fn methods_dashboard_shows_the_stored_metrics() {
    let mut s = Server::start().await;
    let project = s.demo_project().await;
    let r = s
        .client
        .post(format!("{}/dash/benchmark-runs", s.base))
        .bearer_auth(ADMIN_TOKEN)
        .json(&benchmark(project))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
    let run = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();

    let (status, html) = s
        .page(ADMIN_TOKEN, &format!("/dash/methods?run={run}"))
        .await;
    assert_eq!(status, StatusCode::OK, "{html}");
    // Table I: the AUC shown is the stored metric, to three decimals, best in bold.
    let c = cell(&html, r#"data-method="capgrasp-cr" data-alpha="30""#);
    assert!(c.contains("<b>0.412</b>"), "{c}");
    assert!(cell(&html, r#"data-method="capgrasp-cr" data-alpha="60""#).contains("<b>0.422</b>"));
    let g = cell(&html, r#"data-method="graspnet-filter" data-alpha="30""#);
    assert_eq!(strip_tags(g).trim(), "0.287 / 31.0%");
    assert!(!g.contains("<b>"), "the worse method is not bold: {g}");
    // Curves: one plot per half-angle, every method drawn, AUC in the legend.
    assert!(html.contains(r#"data-testid="curves-plot-30""#));
    assert!(html.contains("capgrasp-cr (AUC 0.412)"));
    assert!(html.contains("graspnet-filter (AUC 0.287)"));
    // Table II: successes per object summed over half-angles.
    assert!(html.contains(r#"data-testid="table-two""#));
    assert!(html.contains("<b>122</b> / 200"), "mug: 61 + 61 successes");

    // Filters narrow the table; sorting orders the rows.
    let (_, html) = s
        .page(
            ADMIN_TOKEN,
            &format!("/dash/methods?run={run}&method=graspnet-filter&alpha=60"),
        )
        .await;
    assert!(html.contains(r#"data-method="graspnet-filter" data-alpha="60""#));
    assert!(!html.contains(r#"data-method="capgrasp-cr""#));
    let (_, html) = s
        .page(
            ADMIN_TOKEN,
            &format!("/dash/methods?run={run}&sort=auc&dir=asc"),
        )
        .await;
    let a = html.find(r#"data-method="graspnet-filter""#).unwrap();
    let b = html.find(r#"data-method="capgrasp-cr""#).unwrap();
    assert!(a < b, "ascending AUC puts graspnet-filter first");

    // CSV and SVG downloads carry the same numbers.
    let (status, csv) = s
        .page(ADMIN_TOKEN, &format!("/dash/methods/table.csv?run={run}"))
        .await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        csv.starts_with("method,alpha_deg,auc,kept_ratio,success_rate,grasps,sampling_time_s\n")
    );
    assert!(
        csv.contains("capgrasp-cr,30,0.4123,0.99,0.5,400,0.8\n"),
        "{csv}"
    );
    let (_, csv) = s
        .page(
            ADMIN_TOKEN,
            &format!("/dash/methods/objects.csv?run={run}&alpha=30"),
        )
        .await;
    assert!(csv.contains("mug,capgrasp-cr,100,90,60,0.6\n"), "{csv}");
    let (status, svg) = s
        .page(
            ADMIN_TOKEN,
            &format!("/dash/methods/curves.svg?run={run}&alpha=30"),
        )
        .await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        svg.starts_with("<svg") && svg.matches("<path ").count() == 2,
        "{svg}"
    );
    let (_, svg) = s
        .page(
            ADMIN_TOKEN,
            &format!("/dash/methods/scatter.svg?run={run}&x=sampling_time&y=success_rate"),
        )
        .await;
    assert_eq!(
        svg.matches("<circle").count(),
        4 + 2,
        "four points and two legend marks"
    );
    assert!(svg.contains("sampling time (s per sector / job)"));

    // Bad input is a clear 400, not a panic.
    let (status, html) = s
        .page(ADMIN_TOKEN, &format!("/dash/methods?run={run}&alpha=wide"))
        .await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    assert!(html.contains("alpha must be a number"));
    // A malformed run is refused with the reason.
    let mut bad = benchmark(project);
    bad["metrics"][0]["kept_ratio"] = json!(1.5);
    let r = s
        .client
        .post(format!("{}/dash/benchmark-runs", s.base))
        .bearer_auth(ADMIN_TOKEN)
        .json(&bad)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(r.text().await.unwrap().contains("kept_ratio"));
    s.stop().await;
}

#[tokio::test]
async fn grasp_sets_source_runs_page_and_pagination() {
    let mut s = Server::start().await;
    let project = s.demo_project().await;
    let a = s
        .grasp_set(project, "capgrasp-cr", 30.0, &[true, true, false, true])
        .await;
    let b = s
        .grasp_set(project, "antipodal", 30.0, &[false, true])
        .await;
    for _ in 0..4 {
        s.grasp_set(project, "antipodal", 45.0, &[true]).await;
    }

    // Grasp sets as the source: success / kept per method and half-angle from SQL.
    let (status, html) = s
        .page(
            ADMIN_TOKEN,
            &format!("/dash/methods?source=sets&project={project}"),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{html}");
    let c = cell(&html, r#"data-method="capgrasp-cr" data-alpha="30""#);
    assert_eq!(
        strip_tags(c).trim(),
        "75.0% / 50.0%",
        "3 of 4 succeed, 2 of 4 in the cone"
    );

    // Runs: newest first, 2 per page, the cursor walks every set exactly once.
    let mut seen = Vec::new();
    let mut url = format!("/dash/runs?project={project}&limit=2");
    for _ in 0..10 {
        let (status, html) = s.page(ADMIN_TOKEN, &url).await;
        assert_eq!(status, StatusCode::OK, "{html}");
        let sets = &html[html.find(r#"data-testid="sets-table""#).unwrap()..];
        let sets = &sets[..sets.find("</table>").unwrap()];
        for part in sets.split(r#"data-set-id=""#).skip(1) {
            seen.push(part[..part.find('"').unwrap()].parse::<i64>().unwrap());
        }
        let Some(at) = html.find(r#"data-testid="sets-next""#) else {
            break;
        };
        let before = &html[..at];
        let href = &before[before.rfind("href=\"").unwrap() + 6..];
        url = unescape(&href[..href.find('"').unwrap()]);
    }
    assert_eq!(seen.len(), 6, "{seen:?}");
    let mut sorted = seen.clone();
    sorted.sort_by(|x, y| y.cmp(x));
    assert_eq!(seen, sorted, "newest first");

    // Side by side.
    let (status, html) = s
        .page(ADMIN_TOKEN, &format!("/dash/runs/compare?a={a}&b={b}"))
        .await;
    assert_eq!(status, StatusCode::OK, "{html}");
    assert!(html.contains("capgrasp-cr") && html.contains("antipodal"));
    assert!(html.contains(r#"data-testid="compare-plot""#));
    let (_, csv) = s
        .page(
            ADMIN_TOKEN,
            &format!("/dash/runs/sets.csv?project={project}"),
        )
        .await;
    assert_eq!(csv.lines().count(), 7, "header and six sets: {csv}");
    s.stop().await;
}

#[tokio::test]
async fn review_state_changes_need_the_reviewer_role() {
    let mut s = Server::start().await;
    let project = s.demo_project().await;
    let set = s
        .grasp_set(project, "capgrasp-cr", 30.0, &[true, false])
        .await;
    let viewer = s.user("vera", project, "viewer").await;
    let reviewer = s.user("rita", project, "reviewer").await;
    let outsider_project = {
        let (st, v) = s
            .api(
                ADMIN_TOKEN,
                reqwest::Method::POST,
                "/projects",
                Some(json!({"name": "Other"})),
            )
            .await;
        assert_eq!(st, StatusCode::CREATED, "{v}");
        v["id"].as_i64().unwrap()
    };
    let outsider = s.user("otto", outsider_project, "admin").await;

    let post = |token: &str, path: String, form: Vec<(&'static str, String)>| {
        s.client
            .post(format!("{}{path}", s.base))
            .bearer_auth(token.to_string())
            .form(&form)
            .send()
    };
    // A viewer sees the page, without the forms, and cannot change the state.
    let (status, html) = s.page(&viewer, &format!("/dash/review/sets/{set}")).await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        html.contains(r#"data-testid="read-only""#)
            && !html.contains(r#"data-testid="state-form""#)
    );
    let r = post(
        &viewer,
        format!("/dash/review/sets/{set}/state"),
        vec![("state", "accepted".into())],
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    // Another project's member does not even see it.
    let (status, _) = s.page(&outsider, &format!("/dash/review/sets/{set}")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let r = post(
        &outsider,
        format!("/dash/review/sets/{set}/state"),
        vec![("state", "accepted".into())],
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);

    // A reviewer moves it: in review, then rejected (a reason is required).
    let r = post(
        &reviewer,
        format!("/dash/review/sets/{set}/state"),
        vec![("state", "in_review".into())],
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let r = post(
        &reviewer,
        format!("/dash/review/sets/{set}/state"),
        vec![("state", "rejected".into())],
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let r = post(
        &reviewer,
        format!("/dash/review/sets/{set}/state"),
        vec![
            ("state", "rejected".into()),
            ("verdict", "disagree".into()),
            ("comment", "fingers <collide>".into()),
        ],
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let (_, v) = s
        .api(
            ADMIN_TOKEN,
            reqwest::Method::GET,
            &format!("/grasp-sets/{set}"),
            None,
        )
        .await;
    assert_eq!(v["review_state"], "rejected");
    let (_, html) = s.page(&viewer, &format!("/dash/review/sets/{set}")).await;
    assert!(
        html.contains("fingers") && !html.contains("<collide>"),
        "the reason is escaped"
    );
    assert!(unescape(&html).contains("Rejected: fingers <collide>"));

    // Annotations by author, and a reviewer's vote on one.
    let (_, g) = s
        .api(
            ADMIN_TOKEN,
            reqwest::Method::GET,
            &format!("/grasp-sets/{set}"),
            None,
        )
        .await;
    let grasp = g["grasps"][0]["id"].as_i64().unwrap();
    let (st, ann) = s
        .api(
            ADMIN_TOKEN,
            reqwest::Method::POST,
            "/annotations",
            Some(json!({"grasp_id": grasp, "label": "bad", "comment": "slips"})),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{ann}");
    let ann = ann["id"].as_i64().unwrap();
    let r = post(
        &viewer,
        format!("/dash/review/annotations/{ann}/vote"),
        vec![("verdict", "agree".into())],
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    let r = post(
        &reviewer,
        format!("/dash/review/annotations/{ann}/vote"),
        vec![("verdict", "agree".into())],
    )
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let (_, html) = s
        .page(&reviewer, &format!("/dash/review/sets/{set}?author=admin"))
        .await;
    let row = &html[html
        .find(&format!(r#"data-annotation-id="{ann}""#))
        .unwrap()..];
    assert!(row.contains(r#"<td data-testid="agree-count">1</td>"#));
    assert!(row.contains("slips"));

    // The queue per project and state, and the activity log.
    let (_, html) = s
        .page(
            &viewer,
            &format!("/dash/review?project={project}&state=rejected"),
        )
        .await;
    assert!(html.contains(&format!(r#"data-set-id="{set}""#)));
    assert!(html.contains("rejected: 1"));
    let (_, html) = s
        .page(
            &viewer,
            &format!("/dash/review?project={project}&state=accepted"),
        )
        .await;
    assert!(!html.contains(&format!(r#"data-set-id="{set}""#)));
    let (_, html) = s
        .page(&viewer, &format!("/dash/activity?project={project}"))
        .await;
    assert!(html.contains("review.created") && html.contains("annotation.voted"));
    s.stop().await;
}

#[tokio::test]
async fn browser_sessions_log_in_and_forms_need_the_csrf_token() {
    let mut s = Server::start().await;
    let project = s.demo_project().await;
    let set = s.grasp_set(project, "capgrasp-cr", 30.0, &[true]).await;
    // Without credentials a page sends the browser to the login form.
    let r = s
        .client
        .get(format!("{}/dash/methods", s.base))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(
        r.headers()["location"],
        "/dash/login?next=%2Fdash%2Fmethods"
    );
    // The sign-in form carries a login CSRF token that must match its cookie.
    let form = s
        .client
        .get(format!("{}/dash/login", s.base))
        .send()
        .await
        .unwrap();
    let login_cookie = form.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .split(';')
        .next()
        .unwrap()
        .to_string();
    let html = form.text().await.unwrap();
    let at =
        html.find(r#"name="login_csrf" value=""#).unwrap() + r#"name="login_csrf" value=""#.len();
    let login_csrf = html[at..at + 64].to_string();
    let r = s
        .client
        .post(format!("{}/dash/login", s.base))
        .header("cookie", &login_cookie)
        .form(&[
            ("username", "admin"),
            ("password", "wrong"),
            ("next", "/dash/runs"),
            ("login_csrf", &login_csrf),
        ])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let r = s
        .client
        .post(format!("{}/dash/login", s.base))
        .header("cookie", &login_cookie)
        .form(&[
            ("username", "admin"),
            ("password", ADMIN_PASSWORD),
            ("next", "https://evil.example/"),
            ("login_csrf", &login_csrf),
        ])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(r.headers()["location"], "/dash/methods", "no open redirect");
    let cookie = r
        .headers()
        .get_all("set-cookie")
        .iter()
        .map(|v| v.to_str().unwrap().split(';').next().unwrap().to_string())
        .filter(|c| !c.starts_with("capgrasp_login_csrf="))
        .collect::<Vec<_>>()
        .join("; ");
    let html = s
        .client
        .get(format!("{}/dash/review/sets/{set}", s.base))
        .header("cookie", &cookie)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let at =
        html.find(r#"name="csrf_token" value=""#).unwrap() + r#"name="csrf_token" value=""#.len();
    let csrf = html[at..at + 64].to_string();
    let post = |form: Vec<(&'static str, String)>| {
        s.client
            .post(format!("{}/dash/review/sets/{set}/state", s.base))
            .header("cookie", &cookie)
            .form(&form)
            .send()
    };
    let r = post(vec![("state", "accepted".into())]).await.unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN, "no CSRF token");
    let r = post(vec![
        ("state", "accepted".into()),
        ("csrf_token", "0".repeat(64)),
    ])
    .await
    .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN, "wrong CSRF token");
    let r = post(vec![("state", "accepted".into()), ("csrf_token", csrf)])
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let (_, v) = s
        .api(
            ADMIN_TOKEN,
            reqwest::Method::GET,
            &format!("/grasp-sets/{set}"),
            None,
        )
        .await;
    assert_eq!(v["review_state"], "accepted");
    s.stop().await;
}
