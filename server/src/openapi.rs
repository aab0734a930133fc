//! The OpenAPI 3 document, generated from the handlers' annotations, and a readable API
//! page rendered from it in the browser without any external asset.

use axum::Json;
use axum::response::Html;
use utoipa::OpenApi;

use crate::routes::{
    accounts, annotations, benchmarks, constraints, grasp_sets, health, jobs, objects, reviews,
};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "capgrasp",
        description = "Approach-constrained 6-DoF grasp sampling as a service. Authenticate with \
            `Authorization: Bearer <token>` (`capgrasp token create --user NAME`) or a session \
            cookie from `POST /api/v1/auth/login` plus its CSRF token in `X-CSRF-Token`. Every \
            POST accepts an `Idempotency-Key` header. Errors are `application/problem+json`."
    ),
    paths(
        health::health,
        accounts::login, accounts::logout, accounts::me, accounts::create_user,
        accounts::create_token, accounts::list_tokens, accounts::revoke_token,
        accounts::list_projects, accounts::create_project, accounts::get_project,
        accounts::list_members, accounts::set_member, accounts::activity,
        objects::upload, objects::list, objects::get_one, objects::original, objects::cloud,
        objects::update, objects::delete,
        constraints::create, constraints::list, constraints::get_one, constraints::update,
        constraints::delete,
        grasp_sets::list_methods, grasp_sets::create, grasp_sets::list, grasp_sets::get_one,
        grasp_sets::update, grasp_sets::list_grasps, grasp_sets::add_grasps, grasp_sets::export,
        grasp_sets::get_grasp, grasp_sets::update_grasp,
        annotations::create, annotations::create_on_grasp, annotations::list,
        annotations::get_one, annotations::update, annotations::delete,
        reviews::create, reviews::list, reviews::get_one, reviews::update,
        jobs::enqueue, jobs::get_one, jobs::cancel, jobs::list, jobs::events,
        benchmarks::list, benchmarks::get_one, benchmarks::export_csv,
    ),
    components(schemas(crate::error::Problem)),
    tags(
        (name = "system"), (name = "accounts"), (name = "projects"), (name = "objects"),
        (name = "constraints"), (name = "grasp-sets"), (name = "annotations"),
        (name = "reviews"), (name = "jobs"), (name = "benchmarks"),
    )
)]
pub struct ApiDoc;

pub async fn spec() -> Json<utoipa::openapi::OpenApi> {
    Json(ApiDoc::openapi())
}

/// A self-contained page that lists every operation of the spec.
pub async fn docs_page() -> Html<&'static str> {
    Html(DOCS_PAGE)
}

/// The page's script, served as a file so the page needs no inline script (its
/// Content-Security-Policy allows scripts from this origin only).
pub async fn docs_script() -> impl axum::response::IntoResponse {
    (
        [(
            axum::http::header::CONTENT_TYPE,
            "text/javascript; charset=utf-8",
        )],
        DOCS_SCRIPT,
    )
}

const DOCS_PAGE: &str = r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>capgrasp API</title>
<style>
body{font:15px/1.5 system-ui,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;color:#222}
h2{border-bottom:1px solid #ddd;margin-top:2rem} code,pre{background:#f5f5f5;border-radius:3px}
pre{padding:.5rem;overflow:auto;font-size:13px} .op{margin:.8rem 0;padding:.5rem .8rem;border-left:4px solid #888}
.get{border-color:#2a7} .post{border-color:#27c} .patch{border-color:#c82} .delete{border-color:#c33}
.m{font-weight:bold;text-transform:uppercase;display:inline-block;width:4.5rem} details{margin:.3rem 0}
</style></head><body>
<h1>capgrasp REST API</h1>
<p>Generated from <a href="/api/v1/openapi.json"><code>/api/v1/openapi.json</code></a>.</p>
<div id="intro"></div><div id="ops">Loading…</div>
<script src="/api/docs.js"></script></body></html>"#;

const DOCS_SCRIPT: &str = r#"fetch('/api/v1/openapi.json').then(r => r.json()).then(spec => {
  const esc = s => String(s ?? '').replace(/[&<>"]/g, c => ({'&':'&amp;','<':'&lt;','>':'&gt;','"':'&quot;'}[c]));
  document.getElementById('intro').innerHTML = '<p>' + esc(spec.info.description) + '</p>';
  const byTag = {};
  for (const [path, item] of Object.entries(spec.paths)) {
    for (const [method, op] of Object.entries(item)) {
      const tag = (op.tags && op.tags[0]) || 'other';
      (byTag[tag] = byTag[tag] || []).push({path, method, op});
    }
  }
  let html = '';
  for (const [tag, ops] of Object.entries(byTag)) {
    html += '<h2>' + esc(tag) + '</h2>';
    for (const {path, method, op} of ops) {
      const params = (op.parameters || []).map(p => '<code>' + esc(p.name) + '</code> (' + esc(p.in) + ')').join(', ');
      const responses = Object.entries(op.responses || {}).map(([s, r]) => esc(s) + ' ' + esc(r.description)).join('; ');
      html += '<div class="op ' + esc(method) + '"><span class="m">' + esc(method) + '</span><code>' + esc(path) + '</code>'
        + '<div>' + esc(op.summary || '') + ' ' + esc(op.description || '') + '</div>'
        + (params ? '<div>Parameters: ' + params + '</div>' : '')
        + '<div>Responses: ' + responses + '</div>'
        + (op.requestBody ? '<details><summary>Request body</summary><pre>' + esc(JSON.stringify(op.requestBody, null, 2)) + '</pre></details>' : '')
        + '</div>';
    }
  }
  html += '<h2>Schemas</h2><details><summary>components</summary><pre>' + esc(JSON.stringify(spec.components, null, 2)) + '</pre></details>';
  document.getElementById('ops').innerHTML = html;
}).catch(e => { document.getElementById('ops').textContent = 'Could not load the spec: ' + e; });
"#;
