//! A seeded REST fuzzer: random requests built from the server's own OpenAPI document
//! (every operation, its path and query parameters, bodies generated from its schemas
//! and then mutated: wrong types, huge and non-finite numbers, missing and unknown
//! fields, unknown ids and ids of another project) against a real server on loopback.
//!
//! Properties checked on every response:
//! - no 5xx (a 503 only with `Retry-After`) and no dropped connection (a panic);
//! - nothing a caller outside project B receives names B's data: B's records carry a
//!   marker in every text field, and no 2xx answer to them carries B's project id or
//!   succeeds on a path that names one of B's records.
//!
//! Runs for `CAPGRASP_FUZZ_SECS` seconds (default 20) from `CAPGRASP_FUZZ_SEED`
//! (default: the clock); the seed is printed, and again with every failure, so a run
//! can be repeated: `CAPGRASP_FUZZ_SEED=<seed> cargo test -p capgrasp-server --test
//! api_fuzz`. `scripts/fuzz-api.sh SECONDS` runs it longer.

mod api_common;

use std::collections::HashMap;
use std::time::{Duration, Instant};

use api_common::*;
use capgrasp_server::app;
use reqwest::{Method, StatusCode};
use serde_json::{Map, Value, json};

/// In every text field of project B's records; must never reach anyone outside B.
const MARK: &str = "zqxB7secret";
/// A body placeholder replaced by a raw JSON number serde_json cannot hold.
const RAW: &str = "__raw_number__";
const MAX_FAILURES: usize = 25;

/// splitmix64: small, seedable, the same sequence on every platform.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn chance(&mut self, p: f64) -> bool {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

#[derive(Debug, Clone)]
struct Param {
    name: String,
    location: String,
    schema: Value,
    required: bool,
}

#[derive(Debug, Clone)]
struct Operation {
    method: Method,
    path: String,
    params: Vec<Param>,
    /// (content type, schema)
    body: Option<(String, Value)>,
}

/// Every operation of the OpenAPI document.
fn operations(spec: &Value) -> Vec<Operation> {
    let mut ops = Vec::new();
    for (path, item) in spec["paths"].as_object().expect("paths") {
        for (method, op) in item.as_object().unwrap() {
            let method = match method.as_str() {
                "get" => Method::GET,
                "post" => Method::POST,
                "put" => Method::PUT,
                "patch" => Method::PATCH,
                "delete" => Method::DELETE,
                _ => continue,
            };
            let params = op["parameters"]
                .as_array()
                .map(|ps| {
                    ps.iter()
                        .map(|p| Param {
                            name: p["name"].as_str().unwrap_or_default().to_string(),
                            location: p["in"].as_str().unwrap_or_default().to_string(),
                            schema: p["schema"].clone(),
                            required: p["required"].as_bool().unwrap_or(false),
                        })
                        .collect()
                })
                .unwrap_or_default();
            let body = op["requestBody"]["content"]
                .as_object()
                .and_then(|c| c.iter().next())
                .map(|(ct, media)| (ct.clone(), media["schema"].clone()));
            ops.push(Operation {
                method,
                path: path.clone(),
                params,
                body,
            });
        }
    }
    ops.sort_by(|a, b| (&a.path, a.method.as_str()).cmp(&(&b.path, b.method.as_str())));
    ops
}

/// The kind of record an id names, from a field or the path's resource.
fn kind_of(name: &str, path: &str) -> &'static str {
    let from_field = match name {
        "project_id" | "project" => Some("projects"),
        "object_id" => Some("objects"),
        "constraint_id" => Some("constraints"),
        "grasp_set_id" => Some("grasp-sets"),
        "grasp_id" => Some("grasps"),
        "annotation_id" => Some("annotations"),
        _ => None,
    };
    if let Some(k) = from_field {
        return k;
    }
    let resource = path
        .trim_start_matches("/api/v1/")
        .split('/')
        .next()
        .unwrap_or_default();
    match resource {
        "projects" => "projects",
        "objects" => "objects",
        "constraints" => "constraints",
        "grasp-sets" => "grasp-sets",
        "grasps" => "grasps",
        "annotations" => "annotations",
        "reviews" => "reviews",
        "jobs" => "jobs",
        "tokens" => "tokens",
        "benchmarks" => "benchmarks",
        _ => "other",
    }
}

/// Ids known to exist, by kind, and whose project they belong to.
#[derive(Default)]
struct Pools {
    a: HashMap<&'static str, Vec<Value>>,
    b: HashMap<&'static str, Vec<Value>>,
}

/// Where a generated id came from.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Origin {
    A,
    B,
    Other,
}

struct Gen<'a> {
    rng: &'a mut Rng,
    spec: &'a Value,
    pools: &'a Pools,
    /// Set when the request names one of B's records.
    names_b: bool,
}

const STRINGS: &[&str] = &[
    "",
    "a",
    "good",
    "bad",
    "unsure",
    "accepted",
    "rejected",
    "in_review",
    "viewer",
    "annotator",
    "admin",
    "manual",
    "sample",
    "noop",
    "sleep",
    "evaluate",
    "NaN",
    "Infinity",
    "-Infinity",
    "1e309",
    "-1",
    "0",
    "../../etc/passwd",
    "<script>alert(1)</script>",
    "'; DROP TABLE objects; --",
    "\u{0}",
    "ünïcødé ✓",
    "%00%2e%2e",
    "null",
    "true",
    "{}",
];

const INTS: &[i64] = &[
    0,
    1,
    -1,
    2,
    49,
    50,
    500,
    501,
    1000,
    i32::MAX as i64,
    i64::MAX,
    i64::MIN,
];

const FLOATS: &[f64] = &[
    0.0, 1.0, -1.0, 0.5, 0.001, 1e300, -1e300, 1e-300, 45.0, 90.0, 180.0, 200.0, -5.0,
];

impl Gen<'_> {
    fn resolve<'s>(&'s self, schema: &'s Value) -> &'s Value {
        let mut s = schema;
        for _ in 0..8 {
            match s.get("$ref").and_then(Value::as_str) {
                Some(r) => {
                    let name = r.rsplit('/').next().unwrap_or_default();
                    s = &self.spec["components"]["schemas"][name];
                }
                None => break,
            }
        }
        s
    }

    /// An id for a field of this kind: mostly real ones (A's or B's), sometimes none.
    fn id(&mut self, kind: &'static str) -> (Value, Origin) {
        let roll = self.rng.below(10);
        let (pool, origin) = match roll {
            0..=5 => (self.pools.a.get(kind), Origin::A),
            6..=7 => (self.pools.b.get(kind), Origin::B),
            _ => (None, Origin::Other),
        };
        match pool.filter(|p| !p.is_empty()) {
            Some(p) => (self.rng.pick(p).clone(), origin),
            None => (
                json!(*self.rng.pick(&[0i64, -1, 999_999, i64::MAX])),
                Origin::Other,
            ),
        }
    }

    fn string(&mut self) -> String {
        match self.rng.below(20) {
            0 => "x".repeat(*self.rng.pick(&[255usize, 256, 10_001, 70_000])),
            1 => format!("fz-{}", self.rng.next() % 100_000),
            _ => self.rng.pick(STRINGS).to_string(),
        }
    }

    /// A value that is wrong for any schema in some way.
    fn wrong(&mut self) -> Value {
        match self.rng.below(10) {
            0 => Value::Null,
            1 => json!("NaN"),
            2 => json!(RAW),
            3 => json!(i64::MAX),
            4 => json!(-1e300),
            5 => json!([]),
            6 => json!({}),
            7 => json!(true),
            8 => json!("x".repeat(5000)),
            _ => json!(self.string()),
        }
    }

    fn value(&mut self, schema: &Value, name: &str, path: &str, depth: usize) -> Value {
        if self.rng.chance(0.06) {
            return self.wrong();
        }
        let schema = self.resolve(schema).clone();
        if depth > 6 {
            return Value::Null;
        }
        for key in ["oneOf", "anyOf"] {
            if let Some(alts) = schema[key].as_array().filter(|a| !a.is_empty()) {
                let alt = self.rng.pick(alts).clone();
                return self.value(&alt, name, path, depth + 1);
            }
        }
        if let Some(parts) = schema["allOf"].as_array() {
            let mut merged = Map::new();
            for part in parts.clone() {
                if let Value::Object(o) = self.value(&part, name, path, depth + 1) {
                    merged.extend(o);
                }
            }
            return Value::Object(merged);
        }
        if let Some(choices) = schema["enum"].as_array().filter(|c| !c.is_empty()) {
            return self.rng.pick(choices).clone();
        }
        let types: Vec<String> = match &schema["type"] {
            Value::String(t) => vec![t.clone()],
            Value::Array(ts) => ts
                .iter()
                .filter_map(|t| t.as_str().map(String::from))
                .collect(),
            _ if schema.get("properties").is_some() => vec!["object".into()],
            _ => vec![
                "string".into(),
                "integer".into(),
                "object".into(),
                "array".into(),
            ],
        };
        let non_null: Vec<&String> = types.iter().filter(|t| *t != "null").collect();
        let ty = if non_null.is_empty() || (types.len() > non_null.len() && self.rng.chance(0.1)) {
            "null".to_string()
        } else {
            (*self.rng.pick(&non_null)).clone()
        };
        match ty.as_str() {
            "null" => Value::Null,
            "boolean" => json!(self.rng.chance(0.5)),
            "integer" => {
                if name == "id" || name.ends_with("_id") {
                    let (v, origin) = self.id(kind_of(name, path));
                    self.names_b |= origin == Origin::B;
                    v
                } else {
                    json!(*self.rng.pick(INTS))
                }
            }
            "number" => match self.rng.below(8) {
                0 => json!(self.rng.below(1000) as f64 / 7.0),
                _ => json!(*self.rng.pick(FLOATS)),
            },
            "string" => json!(self.string()),
            "array" => {
                let n = match self.rng.below(12) {
                    0 => 0,
                    1 => *self.rng.pick(&[5usize, 300]),
                    _ => 1 + self.rng.below(4),
                };
                let mut items = schema["items"].clone();
                if items.is_null() {
                    items = json!({});
                }
                let fixed = schema["prefixItems"].as_array().cloned();
                match fixed {
                    Some(prefix) if !self.rng.chance(0.1) => prefix
                        .iter()
                        .map(|s| self.value(s, name, path, depth + 1))
                        .collect(),
                    _ => (0..n)
                        .map(|_| self.value(&items, name, path, depth + 1))
                        .collect(),
                }
            }
            _ => {
                let mut out = Map::new();
                let required: Vec<String> = schema["required"]
                    .as_array()
                    .map(|r| {
                        r.iter()
                            .filter_map(|v| v.as_str().map(String::from))
                            .collect()
                    })
                    .unwrap_or_default();
                if let Some(props) = schema["properties"].as_object() {
                    for (field, sub) in props.clone() {
                        let keep = if required.contains(&field) {
                            !self.rng.chance(0.05)
                        } else {
                            self.rng.chance(0.5)
                        };
                        if keep {
                            let v = self.value(&sub, &field, path, depth + 1);
                            out.insert(field, v);
                        }
                    }
                }
                if self.rng.chance(0.05) {
                    out.insert("unknown_field".into(), self.wrong());
                }
                Value::Object(out)
            }
        }
    }

    /// A path or query parameter as text.
    fn param_text(&mut self, p: &Param, path: &str) -> String {
        if self.rng.chance(0.07) {
            return self
                .rng
                .pick(&[
                    "abc",
                    "",
                    "1.5",
                    "-1",
                    "99999999999999999999",
                    "NaN",
                    "0x10",
                    "%00",
                    "1;2",
                ])
                .to_string();
        }
        let name = p.name.as_str();
        let schema = self.resolve(&p.schema).clone();
        let is_id = name == "id" || name.ends_with("_id") || name == "project";
        if is_id {
            let (v, origin) = self.id(kind_of(name, path));
            self.names_b |= origin == Origin::B;
            return match v {
                Value::String(s) => s,
                other => other.to_string(),
            };
        }
        match self.value(&schema, name, path, 0) {
            Value::String(s) => s,
            Value::Null => String::new(),
            other => other.to_string(),
        }
    }
}

fn encode(s: &str) -> String {
    let mut out = String::new();
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-_.~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// Who sends a request, and whether it may see project B.
#[derive(Clone)]
struct Caller {
    name: &'static str,
    /// The user behind a token (to mint a new one when the fuzzer revokes it).
    user: Option<&'static str>,
    auth: Option<String>,
    sees_b: bool,
}

/// The server under test, with job workers off: jobs are queued, never run (the fuzzer
/// tests the API, not the kinds' CPU time).
struct Fuzzed {
    server: Option<app::RunningServer>,
    base: String,
    client: reqwest::Client,
}

impl Fuzzed {
    fn url(&self, path: &str) -> String {
        format!("{}/api/v1{path}", self.base)
    }

    fn get(&self, token: &str, path: &str) -> reqwest::RequestBuilder {
        self.client.get(self.url(path)).bearer_auth(token)
    }

    fn post(&self, token: &str, path: &str, body: &Value) -> reqwest::RequestBuilder {
        self.client
            .post(self.url(path))
            .bearer_auth(token)
            .json(body)
    }

    /// A new user with `role` in `project`; returns their API token.
    async fn user(&self, name: &str, project: i64, role: &str) -> String {
        created(
            self.post(
                ADMIN_TOKEN,
                "/users",
                &json!({"username": name, "password": "password-of-user"}),
            )
            .send()
            .await
            .unwrap(),
        )
        .await;
        created(
            self.post(
                ADMIN_TOKEN,
                &format!("/projects/{project}/members"),
                &json!({"username": name, "role": role}),
            )
            .send()
            .await
            .unwrap(),
        )
        .await;
        let v = created(
            self.post(
                ADMIN_TOKEN,
                "/tokens",
                &json!({"name": "fuzz", "username": name}),
            )
            .send()
            .await
            .unwrap(),
        )
        .await;
        v["token"].as_str().unwrap().to_string()
    }
}

enum Body {
    None,
    Json(String),
    Raw(String, &'static str),
    Upload(Vec<(String, Vec<u8>, bool)>),
}

fn raw_number(rng: &mut Rng) -> &'static str {
    *rng.pick(&[
        "1e999",
        "-1e999",
        "123456789012345678901234567890",
        "-0",
        "1.7976931348623157e309",
        "0.0000000000000000000000000000001",
    ])
}

fn upload_files() -> Vec<(&'static str, Vec<u8>)> {
    vec![
        ("cube.xyz", cube_xyz()),
        ("cube.ply", {
            let mut s = String::from(
                "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            );
            s.push_str(&String::from_utf8(cube_xyz()).unwrap());
            s.into_bytes()
        }),
        ("junk.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 4294967295\nproperty float x\nend_header\n".to_vec()),
        ("tri.obj", b"v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n".to_vec()),
        ("empty.stl", Vec::new()),
        ("nan.xyz", b"NaN NaN NaN\ninf 0 0\n1e309 1 1\n".to_vec()),
        ("bin.pcd", b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 99999999\nHEIGHT 99999999\nPOINTS 99999999\nDATA binary_compressed\n\xff\xff\xff\x7f\x01\x00\x00\x00".to_vec()),
    ]
}

/// Build one random request.
fn request(
    rng: &mut Rng,
    spec: &Value,
    pools: &Pools,
    ops: &[Operation],
    files: &[(&'static str, Vec<u8>)],
) -> (Method, String, Body, bool) {
    let mut names_b = false;
    // Now and then a method or path the document does not list.
    if rng.chance(0.04) {
        let op = rng.pick(ops);
        let method = rng
            .pick(&[
                Method::PUT,
                Method::DELETE,
                Method::PATCH,
                Method::POST,
                Method::GET,
            ])
            .clone();
        let path = op
            .path
            .replace("{id}", *rng.pick(&["1", "abc", "-1"]))
            .replace(
                "/api/v1",
                *rng.pick(&["/api/v1", "/api/v1/nope", "/api/v2"]),
            );
        return (method, path, Body::Json("{}".into()), false);
    }
    let op = rng.pick(ops).clone();
    let mut g = Gen {
        rng,
        spec,
        pools,
        names_b: false,
    };
    let mut path = op.path.clone();
    let mut query = Vec::new();
    for p in &op.params {
        match p.location.as_str() {
            "path" => {
                let before = g.names_b;
                g.names_b = false;
                let v = g.param_text(p, &op.path);
                names_b |= g.names_b;
                g.names_b = before;
                path = path.replace(&format!("{{{}}}", p.name), &encode(&v));
            }
            "query" if p.required || g.rng.chance(0.5) => {
                let v = g.param_text(p, &op.path);
                query.push(format!("{}={}", encode(&p.name), encode(&v)));
            }
            _ => {}
        }
    }
    g.names_b = false;
    let body = match &op.body {
        None if op.method == Method::POST && g.rng.chance(0.2) => {
            Body::Raw(String::new(), "application/x-www-form-urlencoded")
        }
        None => Body::None,
        Some((ct, _)) if ct.starts_with("multipart/") => {
            let mut parts = Vec::new();
            if !g.rng.chance(0.05) {
                let (name, bytes) = g.rng.pick(files);
                parts.push(("file".to_string(), bytes.clone(), true));
                if g.rng.chance(0.3) {
                    parts.push(("name".into(), name.as_bytes().to_vec(), false));
                }
            }
            if g.rng.chance(0.5) {
                let (v, origin) = g.id("projects");
                g.names_b |= origin == Origin::B;
                let text = match v {
                    Value::String(s) => s,
                    other => other.to_string(),
                };
                parts.push(("project".into(), text.into_bytes(), false));
            }
            if g.rng.chance(0.4) {
                let scale = g.rng.pick(&[
                    "1", "0.001", "0", "-1", "NaN", "inf", "1e300", "1e-300", "x",
                ]);
                parts.push(("scale".into(), scale.as_bytes().to_vec(), false));
            }
            if g.rng.chance(0.05) {
                parts.push(("bogus".into(), b"1".to_vec(), false));
            }
            Body::Upload(parts)
        }
        Some((_, schema)) => {
            let schema = schema.clone();
            let mut v = g.value(&schema, "", &op.path, 0);
            // `POST /jobs` takes any object: give it the shape the kinds expect.
            if op.path == "/api/v1/jobs" && op.method == Method::POST && v.is_object() {
                let kind = *g.rng.pick(&[
                    "noop",
                    "sleep",
                    "sample",
                    "evaluate",
                    "train",
                    "generate-dataset",
                    "benchmark",
                    "nope",
                ]);
                v["kind"] = json!(kind);
                for field in ["project_id", "object_id", "grasp_set_id", "constraint_id"] {
                    if g.rng.chance(0.4) {
                        let (id, origin) = g.id(kind_of(field, &op.path));
                        g.names_b |= origin == Origin::B;
                        v[field] = id;
                    }
                }
                for (field, value) in [
                    ("ms", json!(g.rng.below(50))),
                    ("n", json!(*g.rng.pick(INTS))),
                    ("priority", json!(*g.rng.pick(INTS))),
                    ("method", json!(g.string())),
                    ("tag", json!(g.string())),
                ] {
                    if g.rng.chance(0.3) {
                        v[field] = value;
                    }
                }
            }
            let mut text = v.to_string();
            while text.contains(&format!("\"{RAW}\"")) {
                let n = raw_number(g.rng);
                text = text.replacen(&format!("\"{RAW}\""), n, 1);
            }
            match g.rng.below(40) {
                0 => {
                    let half: String = text.chars().take(text.chars().count() / 2).collect();
                    Body::Raw(half, "application/json")
                }
                1 => Body::Raw(text, "text/plain"),
                2 => Body::Raw("[1,2,3]".into(), "application/json"),
                _ => Body::Json(text),
            }
        }
    };
    names_b |= g.names_b && op.method != Method::GET;
    if !query.is_empty() {
        path = format!("{path}?{}", query.join("&"));
    }
    (op.method, path, body, names_b)
}

/// Every place in `v` where a record says it belongs to `project`.
fn names_project(v: &Value, project: i64) -> bool {
    match v {
        Value::Object(o) => o.iter().any(|(k, x)| {
            (k == "project_id"
                && (x.as_i64() == Some(project) || x.as_str() == Some(&project.to_string())))
                || names_project(x, project)
        }),
        Value::Array(a) => a.iter().any(|x| names_project(x, project)),
        _ => false,
    }
}

/// Remember the id of a record an A caller created, so later requests build on it.
fn learn(pools: &mut Pools, path: &str, v: &Value) {
    // The record created is named by the path's last word: `/grasps/{id}/annotations`.
    let last = path
        .split('?')
        .next()
        .unwrap_or_default()
        .rsplit('/')
        .find(|seg| seg.parse::<i64>().is_err())
        .unwrap_or_default();
    let kind = kind_of("", &format!("/api/v1/{last}"));
    if let Some(id) = v.get("id").filter(|id| id.is_i64() || id.is_string()) {
        let pool = pools.a.entry(kind).or_default();
        if pool.len() < 200 && !pool.contains(id) {
            pool.push(id.clone());
        }
    }
    if let Some(grasps) = v["grasps"].as_array() {
        for g in grasps.iter().take(5) {
            let pool = pools.a.entry("grasps").or_default();
            if pool.len() < 200 {
                pool.push(g["id"].clone());
            }
        }
    }
}

async fn created(r: reqwest::Response) -> Value {
    let status = r.status();
    let text = r.text().await.unwrap();
    assert!(status.is_success(), "setup failed ({status}): {text}");
    serde_json::from_str(&text).unwrap()
}

/// Project A with four users of every role, project B (all its text carrying MARK)
/// with its admin; the pools of their records.
async fn setup(s: &Fuzzed) -> (Vec<Caller>, Pools, i64) {
    let mut pools = Pools::default();
    let mut callers = Vec::new();
    for (who, project_name) in [("a", "fuzz-alpha"), ("b", "fuzz-beta")] {
        let name = if who == "b" {
            format!("{project_name}-{MARK}")
        } else {
            project_name.to_string()
        };
        let description = if who == "b" { MARK } else { "" };
        let project = created(
            s.post(
                ADMIN_TOKEN,
                "/projects",
                &json!({"name": name, "description": description}),
            )
            .send()
            .await
            .unwrap(),
        )
        .await["id"]
            .as_i64()
            .unwrap();
        let pool = if who == "a" {
            &mut pools.a
        } else {
            &mut pools.b
        };
        pool.entry("projects").or_default().push(json!(project));
        let text = if who == "b" { MARK } else { "alpha" };
        for i in 0..2 {
            let r = s
                .client
                .post(s.url("/objects"))
                .bearer_auth(ADMIN_TOKEN)
                .multipart(
                    reqwest::multipart::Form::new()
                        .part(
                            "file",
                            reqwest::multipart::Part::bytes(cube_xyz())
                                .file_name(format!("{text}-{i}.xyz")),
                        )
                        .text("name", format!("{text}-object-{i}"))
                        .text("project", project.to_string()),
                )
                .send()
                .await
                .unwrap();
            let object = created(r).await["id"].as_i64().unwrap();
            pool.entry("objects").or_default().push(json!(object));
            let c = created(
                s.post(
                    ADMIN_TOKEN,
                    "/constraints",
                    &json!({"object_id": object, "name": format!("{text}-cone-{i}"),
                            "axis": [0, 0, 1], "half_angle_deg": 45}),
                )
                .send()
                .await
                .unwrap(),
            )
            .await;
            pool.entry("constraints").or_default().push(c["id"].clone());
            let grasps: Vec<Value> = (0..3)
                .map(|k| json!({"q": [1, 0, 0, 0], "p": [0, 0, 0.1 + k as f64 * 0.01], "score": 0.5}))
                .collect();
            let set = created(
                s.post(
                    ADMIN_TOKEN,
                    "/grasp-sets",
                    &json!({"object_id": object, "constraint_id": c["id"], "method": "manual",
                            "name": format!("{text}-set-{i}"), "grasps": grasps}),
                )
                .send()
                .await
                .unwrap(),
            )
            .await;
            pool.entry("grasp-sets")
                .or_default()
                .push(set["id"].clone());
            for g in set["grasps"].as_array().unwrap() {
                pool.entry("grasps").or_default().push(g["id"].clone());
            }
            let grasp = set["grasps"][0]["id"].clone();
            let a = created(
                s.post(
                    ADMIN_TOKEN,
                    "/annotations",
                    &json!({"grasp_id": grasp, "label": "good", "comment": format!("{text}-note")}),
                )
                .send()
                .await
                .unwrap(),
            )
            .await;
            pool.entry("annotations").or_default().push(a["id"].clone());
            let job = created(
                s.post(
                    ADMIN_TOKEN,
                    "/jobs",
                    &json!({"kind": "noop", "project_id": project, "tag": text}),
                )
                .send()
                .await
                .unwrap(),
            )
            .await;
            pool.entry("jobs").or_default().push(job["id"].clone());
        }
        if who == "a" {
            for (user, role) in [
                ("fz-viewer", "viewer"),
                ("fz-annotator", "annotator"),
                ("fz-reviewer", "reviewer"),
                ("fz-admin", "admin"),
            ] {
                let token = s.user(user, project, role).await;
                callers.push(Caller {
                    name: user,
                    user: Some(user),
                    auth: Some(format!("Bearer {token}")),
                    sees_b: false,
                });
            }
        } else {
            let token = s.user("fz-b-admin", project, "admin").await;
            callers.push(Caller {
                name: "fz-b-admin",
                user: Some("fz-b-admin"),
                auth: Some(format!("Bearer {token}")),
                sees_b: true,
            });
        }
    }
    callers.push(Caller {
        name: "anonymous",
        user: None,
        auth: None,
        sees_b: false,
    });
    callers.push(Caller {
        name: "bad-token",
        user: None,
        auth: Some("Bearer not-a-token".into()),
        sees_b: false,
    });
    let tokens = created(s.get(ADMIN_TOKEN, "/tokens").send().await.unwrap()).await;
    if let Some(items) = tokens["items"].as_array().or(tokens.as_array()) {
        for t in items {
            pools.b.entry("tokens").or_default().push(t["id"].clone());
        }
    }
    let b_project = pools.b["projects"][0].as_i64().unwrap();
    (callers, pools, b_project)
}

/// A new token for a caller whose token the fuzzer revoked.
async fn remint(s: &Fuzzed, caller: &mut Caller) {
    let Some(user) = caller.user else { return };
    let me = s
        .client
        .get(s.url("/auth/me"))
        .header("authorization", caller.auth.clone().unwrap())
        .send()
        .await
        .unwrap();
    if me.status() != StatusCode::UNAUTHORIZED {
        return;
    }
    let v = created(
        s.post(
            ADMIN_TOKEN,
            "/tokens",
            &json!({"name": "fuzz", "username": user}),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    caller.auth = Some(format!("Bearer {}", v["token"].as_str().unwrap()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_requests_from_the_openapi_document_never_fail_or_leak() {
    let seed = std::env::var("CAPGRASP_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
        });
    let secs: u64 = std::env::var("CAPGRASP_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    eprintln!("api_fuzz: seed {seed}, {secs} s (repeat with CAPGRASP_FUZZ_SEED={seed})");

    let tmp = tempfile::tempdir().unwrap();
    let mut config = api_common::config(tmp.path());
    config.workers = 0;
    let server = app::start(config).await.expect("server starts");
    let base = format!("http://{}", server.addr);
    let mut s = Fuzzed {
        server: Some(server),
        base,
        client: reqwest::Client::builder()
            .timeout(Duration::from_secs(30))
            .build()
            .unwrap(),
    };

    let spec = json_ok(s.client.get(s.url("/openapi.json")).send().await.unwrap()).await;
    let ops = operations(&spec);
    assert!(
        ops.len() > 40,
        "the document lists {} operations",
        ops.len()
    );
    let (mut callers, mut pools, b_project) = setup(&s).await;
    let files = upload_files();
    let mut rng = Rng(seed);

    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut failures: Vec<String> = Vec::new();
    let mut count = 0u64;
    let mut by_status: HashMap<u16, u64> = HashMap::new();
    while Instant::now() < deadline && failures.len() < MAX_FAILURES {
        let ci = rng.below(callers.len());
        let caller = callers[ci].clone();
        let (method, path, body, names_b) = request(&mut rng, &spec, &pools, &ops, &files);
        // B's admin may add anyone to B: that would make B visible to A legitimately.
        if caller.sees_b && path.contains("/members") {
            continue;
        }
        let url = format!("{}{path}", s.base);
        let mut req = s.client.request(method.clone(), &url);
        if let Some(a) = &caller.auth {
            req = req.header("authorization", a);
        }
        if method == Method::POST && rng.chance(0.1) {
            req = req.header("idempotency-key", format!("fz-{}", rng.below(50)));
        }
        let body_text;
        req = match body {
            Body::None => {
                body_text = String::new();
                req
            }
            Body::Json(t) => {
                body_text = t.clone();
                req.header("content-type", "application/json").body(t)
            }
            Body::Raw(t, ct) => {
                body_text = format!("({ct}) {t}");
                req.header("content-type", ct).body(t)
            }
            Body::Upload(parts) => {
                body_text = format!(
                    "multipart {:?}",
                    parts
                        .iter()
                        .map(|(n, b, _)| (
                            n.clone(),
                            String::from_utf8_lossy(b)
                                .chars()
                                .take(60)
                                .collect::<String>()
                        ))
                        .collect::<Vec<_>>()
                );
                let mut form = reqwest::multipart::Form::new();
                for (name, bytes, is_file) in parts {
                    let part = reqwest::multipart::Part::bytes(bytes);
                    let part = if is_file {
                        part.file_name("upload.bin")
                    } else {
                        part
                    };
                    form = form.part(name, part);
                }
                req.multipart(form)
            }
        };
        // The request as sent, for the failure report.
        let sent = format!(
            "{method} {path} as {} with body {:?}",
            caller.name,
            body_text.chars().take(400).collect::<String>()
        );
        count += 1;
        let res = match req.send().await {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("no response ({e}) to {sent}"));
                continue;
            }
        };
        let status = res.status();
        *by_status.entry(status.as_u16()).or_default() += 1;
        let retry_after = res.headers().contains_key("retry-after");
        let text = if path.contains("/events") {
            String::new()
        } else {
            match res.text().await {
                Ok(t) => t,
                Err(e) => {
                    failures.push(format!("{status}, body cut off ({e}) for {sent}"));
                    continue;
                }
            }
        };
        if status.is_server_error() && !(status == StatusCode::SERVICE_UNAVAILABLE && retry_after) {
            failures.push(format!(
                "{status} for {sent}: {}",
                text.chars().take(300).collect::<String>()
            ));
        }
        if !caller.sees_b {
            if text.contains(MARK) {
                failures.push(format!(
                    "project B's data in the {status} answer to {sent}: {}",
                    text.chars().take(300).collect::<String>()
                ));
            } else if status.is_success() {
                let v: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
                if names_project(&v, b_project) {
                    failures.push(format!(
                        "a record of project B in the {status} answer to {sent}: {}",
                        text.chars().take(300).collect::<String>()
                    ));
                } else if path_names_b(&path, &pools) {
                    failures.push(format!(
                        "{status}: a caller outside project B reached B's record: {sent}"
                    ));
                } else if names_b && method != Method::GET {
                    failures.push(format!(
                        "{status}: a caller outside project B wrote with B's ids: {sent}"
                    ));
                }
                if method == Method::POST {
                    learn(&mut pools, &path, &v);
                }
            }
        }
        if status == StatusCode::UNAUTHORIZED && caller.user.is_some() {
            remint(&s, &mut callers[ci]).await;
        }
    }
    let mut statuses: Vec<_> = by_status.into_iter().collect();
    statuses.sort();
    eprintln!("api_fuzz: {count} requests, by status {statuses:?}");
    // The server still answers after all that.
    json_ok(s.client.get(s.url("/health")).send().await.unwrap()).await;
    s.server.take().unwrap().shutdown().await.unwrap();
    assert!(
        failures.is_empty(),
        "seed {seed}: {} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Whether the path (not the query) names one of B's records in its id position.
fn path_names_b(path: &str, pools: &Pools) -> bool {
    let bare = path.split('?').next().unwrap_or_default();
    let segments: Vec<&str> = bare.trim_start_matches("/api/v1/").split('/').collect();
    if segments.len() < 2 {
        return false;
    }
    let kind = kind_of("", bare);
    pools.b.get(kind).is_some_and(|ids| {
        ids.iter().any(|id| {
            let text = match id {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            segments[1] == text
        })
    })
}
