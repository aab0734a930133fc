//! A seeded REST fuzzer: random requests built from the server's own OpenAPI document
//! (every operation, its path and query parameters, bodies generated from its schemas
//! and then mutated: wrong types, huge and non-finite numbers, missing and unknown
//! fields, unknown ids and ids of another project), sent to the application in process
//! (`tower::ServiceExt::oneshot` on the router `capgrasp serve` runs, with every layer),
//! so no socket behaviour stands between a request and its answer.
//!
//! Properties checked on every answer:
//! - no 5xx (a 503 only with `Retry-After`) and no panic;
//! - nothing a caller outside project B receives is B's: B's records carry a marker in
//!   every text field, no 2xx answer to them carries B's project id, and none succeeds
//!   on a path that names a record of B or writes with the id of one. Whose a record
//!   is gets read from the database when the answer comes: ids are reused after a
//!   delete, so an id that named B's record when it was drawn may name A's by then.
//!
//! Runs from `CAPGRASP_FUZZ_SEED` (default a fixed seed, so the suite repeats itself) for
//! `CAPGRASP_FUZZ_SECS` seconds (default 45) or `CAPGRASP_FUZZ_REQUESTS` requests
//! (default no limit), whichever ends first. `scripts/fuzz-api.sh SECONDS [SEED]` runs it
//! longer with a seed from the clock; the seed and the request's number are printed with
//! every failure.

mod api_common;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::panic::AssertUnwindSafe;
use std::time::{Duration, Instant};

use api_common::{ADMIN_TOKEN, cube_xyz};
use axum::Router;
use axum::body::Body as HttpBody;
use axum::http::{HeaderMap, Method, Request, StatusCode};
use capgrasp_server::app::{self, AppState};
use futures::FutureExt as _;
use rand::{Rng as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Map, Value, json};
use tower::ServiceExt as _;

/// In every text field of project B's records; must never reach anyone outside B.
const MARK: &str = "zqxB7secret";
/// A body placeholder replaced by a raw JSON number serde_json cannot hold.
const RAW: &str = "__raw_number__";
const MAX_FAILURES: usize = 25;
/// Path and query values are cut to this many characters: a URI must stay under
/// 64 KiB to be one at all (`http::Uri`; hyper answers 414 before routing); long text
/// is still sent in bodies.
const MAX_PARAM_CHARS: usize = 2000;
/// The suite's seed.
const DEFAULT_SEED: u64 = 0x00C0_FFEE_5EED;

/// The fuzzer's random source: ChaCha8, so a seed repeats a run on every platform.
struct Rng(ChaCha8Rng);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }
    fn next(&mut self) -> u64 {
        self.0.random()
    }
    fn below(&mut self, n: usize) -> usize {
        self.0.random_range(0..n.max(1))
    }
    fn chance(&mut self, p: f64) -> bool {
        self.0.random_bool(p.clamp(0.0, 1.0))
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
    /// Every id of an existing record (A's or B's when drawn) the request was given,
    /// with its kind; whose it is now is looked up when the request is sent.
    refs: Vec<(&'static str, Value)>,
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
            Some(p) => {
                let id = self.rng.pick(p).clone();
                self.refs.push((kind, id.clone()));
                (id, origin)
            }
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
                    self.id(kind_of(name, path)).0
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
            let (v, _) = self.id(kind_of(name, path));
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

enum Body {
    None,
    Json(String),
    Raw(String, &'static str),
    Upload(Vec<(String, Vec<u8>, bool)>),
}

fn raw_number(rng: &mut Rng) -> &'static str {
    rng.pick::<&str>(&[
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
) -> Fuzz {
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
            .replace("{id}", rng.pick::<&str>(&["1", "abc", "-1"]))
            .replace(
                "/api/v1",
                rng.pick::<&str>(&["/api/v1", "/api/v1/nope", "/api/v2"]),
            );
        return Fuzz {
            method,
            path,
            body: Body::Json("{}".into()),
            path_refs: Vec::new(),
            write_refs: Vec::new(),
        };
    }
    let op = rng.pick(ops).clone();
    let mut g = Gen {
        rng,
        spec,
        pools,
        refs: Vec::new(),
    };
    let mut path_refs = Vec::new();
    let mut path = op.path.clone();
    let mut query = Vec::new();
    for p in &op.params {
        match p.location.as_str() {
            "path" => {
                let before = g.refs.len();
                let v = g.param_text(p, &op.path);
                path_refs.extend(g.refs[before..].iter().cloned());
                let v: String = v.chars().take(MAX_PARAM_CHARS).collect();
                path = path.replace(&format!("{{{}}}", p.name), &encode(&v));
            }
            "query" if p.required || g.rng.chance(0.5) => {
                let v = g.param_text(p, &op.path);
                let v: String = v.chars().take(MAX_PARAM_CHARS).collect();
                query.push(format!("{}={}", encode(&p.name), encode(&v)));
            }
            _ => {}
        }
    }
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
                let (v, _) = g.id("projects");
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
                        v[field] = g.id(kind_of(field, &op.path)).0;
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
    // A GET's query only narrows what it reads; what it may show is checked on the answer.
    let write_refs = if op.method == Method::GET {
        Vec::new()
    } else {
        g.refs
    };
    if !query.is_empty() {
        path = format!("{path}?{}", query.join("&"));
    }
    Fuzz {
        method: op.method,
        path,
        body,
        path_refs,
        write_refs,
    }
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

/// One generated request.
struct Fuzz {
    method: Method,
    path: String,
    body: Body,
    /// Ids of existing records the path names, with their kind.
    path_refs: Vec<(&'static str, Value)>,
    /// Ids of existing records a write was given anywhere (path, query or body).
    write_refs: Vec<(&'static str, Value)>,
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

struct Answer {
    status: StatusCode,
    headers: HeaderMap,
    body: Vec<u8>,
}

impl Answer {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or(Value::Null)
    }
}

/// The application `capgrasp serve` runs (the same router and layers), with its job
/// workers off: jobs are queued, never run (the fuzzer tests the API, not the kinds'
/// CPU time).
struct App {
    router: Router,
    state: AppState,
}

/// Where every request comes from (the login throttle keys on it).
const PEER: ([u8; 4], u16) = ([127, 0, 0, 1], 40_000);

impl App {
    async fn start(dir: &std::path::Path) -> Self {
        let mut config = api_common::config(dir);
        config.workers = 0;
        let state = app::open_state(config).await.expect("the state opens");
        capgrasp_server::seed::first_start(&state)
            .await
            .expect("first start");
        Self {
            router: app::router(state.clone()),
            state,
        }
    }

    /// Send one request through the router and read its answer (not the body of an
    /// event stream, which does not end). `Err` says what went wrong: a panic while
    /// handling it, or a body that failed while being sent.
    async fn send(
        &self,
        method: Method,
        path: &str,
        auth: Option<&str>,
        headers: &[(&str, String)],
        body: Vec<u8>,
    ) -> Result<Answer, String> {
        let mut builder = Request::builder().method(method).uri(path);
        if let Some(a) = auth {
            builder = builder.header("authorization", a);
        }
        for (name, value) in headers {
            builder = builder.header(*name, value);
        }
        if !body.is_empty() {
            builder = builder.header("content-length", body.len());
        }
        let mut req = builder
            .body(HttpBody::from(body))
            .expect("the fuzzer builds valid requests");
        req.extensions_mut()
            .insert(axum::extract::ConnectInfo(SocketAddr::from(PEER)));
        let streams = path.contains("/events");
        let router = self.router.clone();
        let run = async move {
            let res = router.oneshot(req).await.expect("the router is infallible");
            let (parts, body) = res.into_parts();
            let body = if streams && parts.status.is_success() {
                Ok(Vec::new())
            } else {
                axum::body::to_bytes(body, usize::MAX)
                    .await
                    .map(|b| b.to_vec())
            };
            (parts, body)
        };
        match AssertUnwindSafe(run).catch_unwind().await {
            Ok((parts, Ok(body))) => Ok(Answer {
                status: parts.status,
                headers: parts.headers,
                body,
            }),
            Ok((parts, Err(e))) => Err(format!("{}, then the body failed ({e})", parts.status)),
            Err(panic) => Err(format!(
                "panic ({})",
                panic
                    .downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| panic.downcast_ref::<&str>().copied())
                    .unwrap_or("no message")
            )),
        }
    }

    /// A JSON request of the set-up, which must succeed.
    async fn ok(&self, token: &str, method: Method, path: &str, body: Option<&Value>) -> Value {
        let (headers, bytes) = match body {
            Some(b) => (
                vec![("content-type", "application/json".to_string())],
                b.to_string().into_bytes(),
            ),
            None => (Vec::new(), Vec::new()),
        };
        let auth = format!("Bearer {token}");
        let path = format!("/api/v1{path}");
        let a = self
            .send(method.clone(), &path, Some(&auth), &headers, bytes)
            .await
            .unwrap();
        assert!(
            a.status.is_success(),
            "set-up: {method} {path} answered {}: {}",
            a.status,
            a.text()
        );
        a.json()
    }

    /// A new user with `role` in `project`; returns their API token.
    async fn user(&self, name: &str, project: i64, role: &str) -> String {
        let user = json!({"username": name, "password": "password-of-user"});
        self.ok(ADMIN_TOKEN, Method::POST, "/users", Some(&user))
            .await;
        let member = json!({"username": name, "role": role});
        let path = format!("/projects/{project}/members");
        self.ok(ADMIN_TOKEN, Method::POST, &path, Some(&member))
            .await;
        self.mint(name).await
    }

    /// A new API token of `user`.
    async fn mint(&self, user: &str) -> String {
        let token = json!({"name": "fuzz", "username": user});
        let v = self
            .ok(ADMIN_TOKEN, Method::POST, "/tokens", Some(&token))
            .await;
        v["token"].as_str().unwrap().to_string()
    }

    /// The project a record of this kind belongs to now (for a token: its user), or
    /// None when there is no such record.
    async fn owner(&self, kind: &str, id: &Value) -> Option<i64> {
        let sql = match kind {
            "projects" => "SELECT id FROM projects WHERE id = ?",
            "objects" => "SELECT project_id FROM objects WHERE id = ?",
            "constraints" => "SELECT project_id FROM constraints WHERE id = ?",
            "grasp-sets" => "SELECT project_id FROM grasp_sets WHERE id = ?",
            "grasps" => {
                "SELECT s.project_id FROM grasps g JOIN grasp_sets s ON s.id = g.grasp_set_id
                 WHERE g.id = ?"
            }
            "annotations" => {
                "SELECT s.project_id FROM annotations a JOIN grasps g ON g.id = a.grasp_id
                 JOIN grasp_sets s ON s.id = g.grasp_set_id WHERE a.id = ?"
            }
            "reviews" => {
                "SELECT s.project_id FROM reviews r JOIN grasp_sets s ON s.id = r.grasp_set_id
                 WHERE r.id = ?"
            }
            "jobs" => "SELECT CAST(project_id AS INTEGER) FROM jobs WHERE id = ?",
            "tokens" => "SELECT user_id FROM api_tokens WHERE id = ?",
            _ => return None,
        };
        let id = match id {
            Value::String(s) => s.clone(),
            Value::Number(n) => n.to_string(),
            _ => return None,
        };
        sqlx::query_scalar::<_, Option<i64>>(sql)
            .bind(id)
            .fetch_optional(&self.state.db)
            .await
            .expect("the ownership query runs")
            .flatten()
    }

    async fn user_id(&self, username: &str) -> i64 {
        sqlx::query_scalar("SELECT id FROM users WHERE username = ?")
            .bind(username)
            .fetch_one(&self.state.db)
            .await
            .unwrap()
    }
}

/// A multipart/form-data body of `(field, bytes, file name)` parts; returns the content
/// type (with its boundary) and the body.
fn form(parts: &[(&str, &[u8], Option<&str>)]) -> (String, Vec<u8>) {
    const BOUNDARY: &str = "capgrasp-fuzz-7d1c0b5e";
    let mut body = Vec::new();
    for (name, bytes, file_name) in parts {
        body.extend_from_slice(format!("--{BOUNDARY}\r\n").as_bytes());
        let disposition = match file_name {
            Some(f) => format!(
                "Content-Disposition: form-data; name=\"{name}\"; filename=\"{f}\"\r\nContent-Type: application/octet-stream\r\n"
            ),
            None => format!("Content-Disposition: form-data; name=\"{name}\"\r\n"),
        };
        body.extend_from_slice(disposition.as_bytes());
        body.extend_from_slice(b"\r\n");
        body.extend_from_slice(bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{BOUNDARY}--\r\n").as_bytes());
    (format!("multipart/form-data; boundary={BOUNDARY}"), body)
}

/// Whose records the callers of the fuzzer may and may not see.
struct World {
    callers: Vec<Caller>,
    pools: Pools,
    b_project: i64,
    b_user: i64,
}

/// Project A with four users of every role, project B (all its text carrying MARK)
/// with its admin; the pools of their records.
async fn setup(app: &App) -> World {
    let mut pools = Pools::default();
    let mut callers = Vec::new();
    for (who, project_name) in [("a", "fuzz-alpha"), ("b", "fuzz-beta")] {
        let name = if who == "b" {
            format!("{project_name}-{MARK}")
        } else {
            project_name.to_string()
        };
        let description = if who == "b" { MARK } else { "" };
        let project = app
            .ok(
                ADMIN_TOKEN,
                Method::POST,
                "/projects",
                Some(&json!({"name": name, "description": description})),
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
            let file_name = format!("{text}-{i}.xyz");
            let object_name = format!("{text}-object-{i}");
            let project_text = project.to_string();
            let (ct, body) = form(&[
                ("file", &cube_xyz(), Some(&file_name)),
                ("name", object_name.as_bytes(), None),
                ("project", project_text.as_bytes(), None),
            ]);
            let a = app
                .send(
                    Method::POST,
                    "/api/v1/objects",
                    Some(&format!("Bearer {ADMIN_TOKEN}")),
                    &[("content-type", ct)],
                    body,
                )
                .await
                .unwrap();
            assert!(a.status.is_success(), "upload: {}", a.text());
            let object = a.json()["id"].as_i64().unwrap();
            pool.entry("objects").or_default().push(json!(object));
            let c = app
                .ok(
                    ADMIN_TOKEN,
                    Method::POST,
                    "/constraints",
                    Some(
                        &json!({"object_id": object, "name": format!("{text}-cone-{i}"),
                            "axis": [0, 0, 1], "half_angle_deg": 45}),
                    ),
                )
                .await;
            pool.entry("constraints").or_default().push(c["id"].clone());
            let grasps: Vec<Value> = (0..3)
                .map(|k| json!({"q": [1, 0, 0, 0], "p": [0, 0, 0.1 + k as f64 * 0.01], "score": 0.5}))
                .collect();
            let set = app
                .ok(
                    ADMIN_TOKEN,
                    Method::POST,
                    "/grasp-sets",
                    Some(
                        &json!({"object_id": object, "constraint_id": c["id"], "method": "manual",
                            "name": format!("{text}-set-{i}"), "grasps": grasps}),
                    ),
                )
                .await;
            pool.entry("grasp-sets")
                .or_default()
                .push(set["id"].clone());
            for g in set["grasps"].as_array().unwrap() {
                pool.entry("grasps").or_default().push(g["id"].clone());
            }
            let grasp = set["grasps"][0]["id"].clone();
            let a = app
                .ok(
                    ADMIN_TOKEN,
                    Method::POST,
                    "/annotations",
                    Some(&json!({"grasp_id": grasp, "label": "good",
                                 "comment": format!("{text}-note")})),
                )
                .await;
            pool.entry("annotations").or_default().push(a["id"].clone());
            let job = app
                .ok(
                    ADMIN_TOKEN,
                    Method::POST,
                    "/jobs",
                    Some(&json!({"kind": "noop", "project_id": project, "tag": text})),
                )
                .await;
            pool.entry("jobs").or_default().push(job["id"].clone());
        }
        let users: &[(&'static str, &str)] = if who == "a" {
            &[
                ("fz-viewer", "viewer"),
                ("fz-annotator", "annotator"),
                ("fz-reviewer", "reviewer"),
                ("fz-admin", "admin"),
            ]
        } else {
            &[("fz-b-admin", "admin")]
        };
        for (user, role) in users {
            let token = app.user(user, project, role).await;
            callers.push(Caller {
                name: user,
                user: Some(user),
                auth: Some(format!("Bearer {token}")),
                sees_b: who == "b",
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
    let b_user = app.user_id("fz-b-admin").await;
    let tokens: Vec<(i64, i64)> = sqlx::query_as("SELECT id, user_id FROM api_tokens")
        .fetch_all(&app.state.db)
        .await
        .unwrap();
    for (id, user) in tokens {
        let pool = if user == b_user {
            &mut pools.b
        } else {
            &mut pools.a
        };
        pool.entry("tokens").or_default().push(json!(id));
    }
    let b_project = pools.b["projects"][0].as_i64().unwrap();
    World {
        callers,
        pools,
        b_project,
        b_user,
    }
}

/// A new token for a caller whose token the fuzzer revoked.
async fn remint(app: &App, caller: &mut Caller) {
    let Some(user) = caller.user else { return };
    let me = app
        .send(
            Method::GET,
            "/api/v1/auth/me",
            caller.auth.as_deref(),
            &[],
            Vec::new(),
        )
        .await
        .unwrap();
    if me.status == StatusCode::UNAUTHORIZED {
        caller.auth = Some(format!("Bearer {}", app.mint(user).await));
    }
}

fn env<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|s| s.parse().ok())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_requests_from_the_openapi_document_never_fail_or_leak() {
    let seed: u64 = env("CAPGRASP_FUZZ_SEED").unwrap_or(DEFAULT_SEED);
    let secs: u64 = env("CAPGRASP_FUZZ_SECS").unwrap_or(45);
    let max_requests: u64 = env("CAPGRASP_FUZZ_REQUESTS").unwrap_or(u64::MAX);
    eprintln!("api_fuzz: seed {seed}, {secs} s (repeat with CAPGRASP_FUZZ_SEED={seed})");

    let tmp = tempfile::tempdir().unwrap();
    let app = App::start(tmp.path()).await;
    let spec = app
        .ok(ADMIN_TOKEN, Method::GET, "/openapi.json", None)
        .await;
    let ops = operations(&spec);
    assert!(
        ops.len() > 40,
        "the document lists {} operations",
        ops.len()
    );
    let World {
        mut callers,
        mut pools,
        b_project,
        b_user,
    } = setup(&app).await;
    let files = upload_files();
    let mut rng = Rng::new(seed);

    let started = Instant::now();
    let deadline = started + Duration::from_secs(secs);
    let mut failures: Vec<String> = Vec::new();
    let mut count = 0u64;
    let mut by_status: HashMap<u16, u64> = HashMap::new();
    let mut slowest = (Duration::ZERO, String::new());
    while Instant::now() < deadline && count < max_requests && failures.len() < MAX_FAILURES {
        let ci = rng.below(callers.len());
        let caller = callers[ci].clone();
        let fz = request(&mut rng, &spec, &pools, &ops, &files);
        // B's admin may add anyone to B: that would make B visible to A legitimately.
        if caller.sees_b && fz.path.contains("/members") {
            continue;
        }
        let mut headers: Vec<(&str, String)> = Vec::new();
        if fz.method == Method::POST && rng.chance(0.1) {
            headers.push(("idempotency-key", format!("fz-{}", rng.below(50))));
        }
        let (body_text, bytes) = match fz.body {
            Body::None => (String::new(), Vec::new()),
            Body::Json(t) => {
                headers.push(("content-type", "application/json".into()));
                (t.clone(), t.into_bytes())
            }
            Body::Raw(t, ct) => {
                headers.push(("content-type", ct.into()));
                (format!("({ct}) {t}"), t.into_bytes())
            }
            Body::Upload(parts) => {
                let text = format!(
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
                let parts: Vec<(&str, &[u8], Option<&str>)> = parts
                    .iter()
                    .map(|(n, b, is_file)| {
                        (n.as_str(), b.as_slice(), is_file.then_some("upload.bin"))
                    })
                    .collect();
                let (ct, body) = form(&parts);
                headers.push(("content-type", ct));
                (text, body)
            }
        };
        count += 1;
        // The request as sent, for the failure report.
        let sent = format!(
            "request {count}: {} {} as {} with body {:?}",
            fz.method,
            fz.path,
            caller.name,
            body_text.chars().take(400).collect::<String>()
        );
        // Which of the records the request names are B's, before it runs.
        let mut b_path = Vec::new();
        let mut b_write = Vec::new();
        if !caller.sees_b {
            let is_b = |kind: &str, owner: Option<i64>| {
                owner == Some(if kind == "tokens" { b_user } else { b_project })
            };
            for (kind, id) in &fz.path_refs {
                if is_b(kind, app.owner(kind, id).await) {
                    b_path.push(format!("{kind} {id}"));
                }
            }
            for (kind, id) in &fz.write_refs {
                if is_b(kind, app.owner(kind, id).await) {
                    b_write.push(format!("{kind} {id}"));
                }
            }
        }
        let sent_at = Instant::now();
        let answer = match app
            .send(
                fz.method.clone(),
                &fz.path,
                caller.auth.as_deref(),
                &headers,
                bytes,
            )
            .await
        {
            Ok(a) => a,
            Err(e) => {
                failures.push(format!("{e} for {sent}"));
                continue;
            }
        };
        let took = sent_at.elapsed();
        if took > slowest.0 {
            slowest = (took, sent.clone());
        }
        let status = answer.status;
        *by_status.entry(status.as_u16()).or_default() += 1;
        let text = answer.text();
        let retry_after = answer.headers.contains_key("retry-after");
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
                let v = answer.json();
                if names_project(&v, b_project) {
                    failures.push(format!(
                        "a record of project B in the {status} answer to {sent}: {}",
                        text.chars().take(300).collect::<String>()
                    ));
                } else if !b_path.is_empty() {
                    failures.push(format!(
                        "{status}: a caller outside project B reached B's {}: {sent}",
                        b_path.join(", ")
                    ));
                } else if !b_write.is_empty() {
                    failures.push(format!(
                        "{status}: a caller outside project B wrote with B's {}: {sent}",
                        b_write.join(", ")
                    ));
                }
                if fz.method == Method::POST {
                    learn(&mut pools, &fz.path, &v);
                }
            }
        }
        if status == StatusCode::UNAUTHORIZED && caller.user.is_some() {
            remint(&app, &mut callers[ci]).await;
        }
    }
    let mut statuses: Vec<_> = by_status.into_iter().collect();
    statuses.sort();
    eprintln!(
        "api_fuzz: {count} requests in {:.1} s, by status {statuses:?}",
        started.elapsed().as_secs_f64()
    );
    eprintln!(
        "api_fuzz: the slowest answer took {:.2} s: {}",
        slowest.0.as_secs_f64(),
        slowest.1
    );
    // The application still answers after all that.
    app.ok(ADMIN_TOKEN, Method::GET, "/health", None).await;
    app.state.db.close().await;
    assert!(
        failures.is_empty(),
        "seed {seed}: {} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// What an oracle that judged ids by where they were drawn from reported as leaks:
/// SQLite reuses the largest id once its row is deleted (no AUTOINCREMENT), so after
/// B's admin purges B's newest object (and with it its cone and grasp set), A's next
/// records get the same ids, and A reading them is no leak. The fuzzer looks up whose
/// a record is when the request is sent.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ids_reused_after_a_purge_are_judged_by_their_current_project() {
    let tmp = tempfile::tempdir().unwrap();
    let app = App::start(tmp.path()).await;
    let world = setup(&app).await;
    let token_of = |name: &str| {
        world
            .callers
            .iter()
            .find(|c| c.name == name)
            .and_then(|c| c.auth.clone())
            .unwrap()
    };
    let b_object = &world.pools.b["objects"][1];
    let b_set = world.pools.b["grasp-sets"][1].clone();
    assert_eq!(app.owner("grasp-sets", &b_set).await, Some(world.b_project));
    let purge = app
        .send(
            Method::DELETE,
            &format!("/api/v1/objects/{b_object}?purge=true"),
            Some(&token_of("fz-b-admin")),
            &[],
            Vec::new(),
        )
        .await
        .unwrap();
    assert_eq!(purge.status, StatusCode::NO_CONTENT, "{}", purge.text());
    assert_eq!(app.owner("grasp-sets", &b_set).await, None);

    let a_object = &world.pools.a["objects"][0];
    let body = json!({"object_id": a_object, "method": "manual", "name": "after the purge",
                      "grasps": [{"q": [1, 0, 0, 0], "p": [0, 0, 0.1]}]});
    let created = app
        .send(
            Method::POST,
            "/api/v1/grasp-sets",
            Some(&token_of("fz-annotator")),
            &[("content-type", "application/json".into())],
            body.to_string().into_bytes(),
        )
        .await
        .unwrap();
    assert_eq!(created.status, StatusCode::CREATED, "{}", created.text());
    let a_set = created.json()["id"].clone();
    assert_eq!(a_set, b_set, "the purged set's id is reused");
    let a_project = world.pools.a["projects"][0].as_i64();
    assert_eq!(app.owner("grasp-sets", &a_set).await, a_project);

    // What the old oracle flagged: A's viewer reads A's set under B's former id.
    let read = app
        .send(
            Method::GET,
            &format!("/api/v1/grasp-sets/{a_set}/grasps"),
            Some(&token_of("fz-viewer")),
            &[],
            Vec::new(),
        )
        .await
        .unwrap();
    assert_eq!(read.status, StatusCode::OK);
    assert!(!read.text().contains(MARK));
    app.state.db.close().await;
}
