//! Jobs through the `capgrasp-jobs` queue: enqueue, get, list, cancel, and a
//! Server-Sent Events stream of progress that resumes from `Last-Event-ID`.

use std::collections::VecDeque;
use std::convert::Infallible;

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::routing::{get, post};
use capgrasp_jobs::{JobEvent, JobFilter, JobId, JobRecord, JobStatus, NewJob, Queue};
use capgrasp_store::{Role, grasp_sets, objects, projects};
use futures::Stream;
use serde::{Deserialize, Serialize};
use tokio::sync::broadcast;

use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::{ApiError, ApiResult};
use crate::extract::{ApiJson, ApiPath, ApiQuery};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/jobs", get(list).post(enqueue))
        .route("/jobs/{id}", get(get_one))
        .route("/jobs/{id}/cancel", post(cancel))
        .route("/jobs/{id}/events", get(events))
}

/// Events after which a job changes no more.
const TERMINAL_EVENTS: [&str; 4] = ["succeeded", "failed", "cancelled", "dead"];
const BACKLOG_BATCH: u32 = 1000;

/// The project a job acts in when the request names none: that of the object or grasp
/// set its payload names, or the caller's first writable project. Every other id the
/// payload names is then checked by the queue to lie in that project.
async fn project_of_payload(
    state: &AppState,
    who: &Principal,
    payload: &serde_json::Value,
) -> ApiResult<i64> {
    let id_field = |name: &str| payload.get(name).and_then(serde_json::Value::as_i64);
    if let Some(object_id) = id_field("object_id") {
        let object = objects::get_object(&state.db, object_id).await?;
        who.require(state, object.project_id, Role::Viewer, "object")
            .await?;
        return Ok(object.project_id);
    }
    if let Some(set_id) = id_field("grasp_set_id") {
        let set = grasp_sets::get_grasp_set(&state.db, set_id).await?;
        who.require(state, set.project_id, Role::Viewer, "grasp set")
            .await?;
        return Ok(set.project_id);
    }
    super::default_project(state, who, Role::Annotator).await
}

/// Who may enqueue the heavy job kinds (`generate-dataset`, `train`, `benchmark`: every
/// core for minutes to hours, and files in the data folder): `capgrasp serve
/// --heavy-jobs`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum HeavyJobs {
    /// Server admins only (the default).
    #[default]
    Admins,
    /// Also the admins of the job's project (any user who creates a project is its
    /// admin, so this opens the kinds to every account on the server).
    ProjectAdmins,
}

/// The role a caller needs in the job's project to enqueue `kind`: an annotator for
/// the light kinds, a project admin for the heavy ones (and then [`HeavyJobs`] decides
/// whether that is enough).
fn role_to_enqueue(heavy: bool) -> Role {
    if heavy { Role::Admin } else { Role::Annotator }
}

/// Bounds of a job's `priority` (higher runs first). Anyone may lower their job down to
/// `MIN_PRIORITY`; raising it above others' is capped by role, so an annotator cannot
/// jump the queue of the whole server.
pub const MIN_PRIORITY: i64 = -1000;

/// The highest `priority` a caller with `role` in the job's project may set.
pub fn max_priority(role: Role, server_admin: bool) -> i64 {
    if server_admin {
        return 1000;
    }
    match role {
        Role::Viewer | Role::Annotator => 0,
        Role::Reviewer => 10,
        Role::Admin => 100,
    }
}

fn check_priority(priority: i64, role: Role, server_admin: bool) -> ApiResult<()> {
    let max = max_priority(role, server_admin);
    if (MIN_PRIORITY..=max).contains(&priority) {
        return Ok(());
    }
    let who = if server_admin {
        "a server admin".to_string()
    } else {
        format!("the {role} role")
    };
    Err(ApiError::unprocessable(format!(
        "priority must be between {MIN_PRIORITY} and {max} for {who}, got {priority}"
    )))
}

/// Enqueue a job: `{"kind": "sample", "object_id": 1, "constraint": {...}, "method":
/// "capgrasp-cr", "n": 200}`; every field but `kind`, `project_id` and `priority` is the
/// kind's payload, validated before anything is stored (422 when it does not fit). Every
/// object, grasp set and constraint the payload names must be in the job's project (404
/// otherwise, the same answer as for an id that does not exist).
#[utoipa::path(post, path = "/api/v1/jobs", tag = "jobs",
    request_body(content = Object, description = "`kind` plus the kind's payload fields"),
    responses((status = 202, description = "the queued job"),
        (status = 403, body = crate::error::Problem, description = "`train`, `generate-dataset` and `benchmark` need a server admin (or, with `--heavy-jobs project-admins`, a project admin)"),
        (status = 404, body = crate::error::Problem, description = "the project, or an id the payload names, is not visible in the job's project"),
        (status = 422, body = crate::error::Problem, description = "a bad payload, or a `priority` above the caller's cap")))]
pub async fn enqueue(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(body): ApiJson<serde_json::Map<String, serde_json::Value>>,
) -> ApiResult<(StatusCode, Json<JobRecord>)> {
    let mut payload = body;
    let kind = match payload.remove("kind") {
        Some(serde_json::Value::String(k)) => k,
        _ => {
            return Err(ApiError::unprocessable(
                "the body needs a string field `kind`",
            ));
        }
    };
    let priority = match payload.remove("priority") {
        None => 0,
        Some(v) => v
            .as_i64()
            .ok_or_else(|| ApiError::unprocessable("priority must be an integer"))?,
    };
    // `project_id` places the job; it is the job record's, not the kind's payload.
    let explicit_project = match payload.remove("project_id") {
        None => None,
        Some(v) => Some(
            v.as_i64()
                .ok_or_else(|| ApiError::unprocessable("project_id must be an integer"))?,
        ),
    };
    let payload = serde_json::Value::Object(payload);
    let project_id = match explicit_project {
        Some(p) => p,
        None => project_of_payload(&state, &who, &payload).await?,
    };
    let heavy = state.queue.registry().is_heavy(&kind);
    let role = who
        .require(&state, project_id, role_to_enqueue(heavy), "project")
        .await?;
    if heavy && !who.user.is_admin && state.config.heavy_jobs == HeavyJobs::Admins {
        return Err(ApiError::forbidden(format!(
            "`{kind}` jobs are run by server admins on this server (capgrasp serve --heavy-jobs)"
        )));
    }
    check_priority(priority, role, who.user.is_admin)?;
    let job = NewJob::new(kind, payload)
        .priority(priority)
        .created_by(who.user.id.to_string())
        .project(project_id.to_string());
    let record = state.queue.enqueue(job).await?;
    Ok((StatusCode::ACCEPTED, Json(record)))
}

async fn visible(state: &AppState, who: &Principal, id: JobId, min: Role) -> ApiResult<JobRecord> {
    let job = state.queue.get(id).await?;
    match job
        .project_id
        .as_deref()
        .and_then(|p| p.parse::<i64>().ok())
    {
        Some(project_id) => {
            who.require(state, project_id, min, "job").await?;
        }
        // Jobs outside projects (e.g. enqueued by `capgrasp worker` tooling): admins and
        // their creator only.
        None => {
            let mine = job.created_by.as_deref() == Some(who.user.id.to_string().as_str());
            if !(who.user.is_admin || mine) {
                return Err(ApiError::not_found("job"));
            }
        }
    }
    Ok(job)
}

fn parse_job_id(s: &str) -> ApiResult<JobId> {
    s.parse::<JobId>().map_err(|_| ApiError::not_found("job"))
}

#[utoipa::path(get, path = "/api/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, description = "the job"), (status = 404, body = crate::error::Problem)))]
pub async fn get_one(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Json<JobRecord>> {
    Ok(Json(
        visible(&state, &who, parse_job_id(&id)?, Role::Viewer).await?,
    ))
}

/// Ask a job to stop (a queued one is cancelled at once).
#[utoipa::path(post, path = "/api/v1/jobs/{id}/cancel", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, description = "the job")))]
pub async fn cancel(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Json<JobRecord>> {
    let id = parse_job_id(&id)?;
    visible(&state, &who, id, Role::Annotator).await?;
    Ok(Json(state.queue.cancel(id).await?))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// queued, running, succeeded, failed, cancelled or dead.
    pub status: Option<String>,
    pub kind: Option<String>,
    pub project_id: Option<i64>,
    pub cursor: Option<String>,
    pub limit: Option<u32>,
}

#[derive(Debug, Serialize)]
pub struct JobList {
    pub items: Vec<JobRecord>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub next_cursor: Option<String>,
}

/// Jobs in the caller's projects, newest first.
#[utoipa::path(get, path = "/api/v1/jobs", tag = "jobs", params(ListParams),
    responses((status = 200, description = "`{items, next_cursor}`")))]
pub async fn list(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiQuery(q): ApiQuery<ListParams>,
) -> ApiResult<Json<JobList>> {
    let status = q
        .status
        .as_deref()
        .map(str::parse::<JobStatus>)
        .transpose()
        .map_err(|e| ApiError::bad_request(e.to_string()))?;
    let cursor = q
        .cursor
        .as_deref()
        .filter(|c| !c.is_empty())
        .map(|c| c.parse::<JobId>())
        .transpose()
        .map_err(|_| ApiError::bad_request("cursor is not one this server issued"))?;
    if let Some(p) = q.project_id {
        who.require(&state, p, Role::Viewer, "project").await?;
    }
    let project_ids = if who.user.is_admin {
        None
    } else {
        Some(
            projects::projects_of(&state.db, who.user.id)
                .await?
                .into_iter()
                .map(|p| p.id.to_string())
                .collect(),
        )
    };
    let filter = JobFilter {
        status,
        kind: q.kind,
        project_id: q.project_id.map(|p| p.to_string()),
        project_ids,
        created_by: None,
        cursor,
        limit: q.limit,
    };
    let page = state.queue.list(&filter).await?;
    Ok(Json(JobList {
        items: page.jobs,
        next_cursor: page.next_cursor.map(|c| c.to_string()),
    }))
}

/// Progress as Server-Sent Events: `id` is the event id (send it back as
/// `Last-Event-ID` to resume), `event` is the kind (`running`, `progress`, `succeeded`,
/// ...), `data` is JSON `{status, progress, message, ...}`. The stream ends after the
/// job's terminal event.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/events", tag = "jobs", params(("id" = String, Path),
    ("Last-Event-ID" = Option<String>, Header, description = "resume after this event")),
    responses((status = 200, content_type = "text/event-stream", description = "the event stream")))]
pub async fn events(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<EventParams>,
    headers: HeaderMap,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let id = parse_job_id(&id)?;
    let job = visible(&state, &who, id, Role::Viewer).await?;
    let last = match headers.get("last-event-id").and_then(|v| v.to_str().ok()) {
        Some(v) => Some(
            v.trim()
                .parse::<i64>()
                .map_err(|_| ApiError::bad_request("Last-Event-ID must be an event id"))?,
        ),
        None => q.after,
    };
    // Subscribe before reading the backlog so nothing committed in between is missed.
    let rx = state.queue.subscribe().await?;
    let backlog = backlog(&state.queue, id, last).await?;
    let finished = job.status.is_terminal() && backlog.is_empty();
    let feed = Feed {
        queue: state.queue.clone(),
        job_id: id,
        last,
        backlog,
        rx,
        stopping: state.stopping.clone(),
        done: finished,
    };
    Ok(Sse::new(futures::stream::unfold(feed, Feed::next)).keep_alive(KeepAlive::default()))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct EventParams {
    /// Resume after this event id (for clients that cannot set `Last-Event-ID`).
    pub after: Option<i64>,
}

async fn backlog(queue: &Queue, id: JobId, after: Option<i64>) -> ApiResult<VecDeque<JobEvent>> {
    let mut out = VecDeque::new();
    let mut cursor = after;
    loop {
        let batch = queue.events_after(id, cursor, BACKLOG_BATCH).await?;
        let n = batch.len();
        cursor = batch.last().map(|e| e.id).or(cursor);
        out.extend(batch);
        if n < BACKLOG_BATCH as usize {
            return Ok(out);
        }
    }
}

struct Feed {
    queue: Queue,
    job_id: JobId,
    last: Option<i64>,
    backlog: VecDeque<JobEvent>,
    rx: broadcast::Receiver<JobEvent>,
    /// Server shutdown ends the stream (the client resumes with Last-Event-ID).
    stopping: tokio::sync::watch::Receiver<bool>,
    done: bool,
}

impl Feed {
    async fn next(mut self) -> Option<(Result<Event, Infallible>, Self)> {
        if self.done {
            return None;
        }
        loop {
            if let Some(ev) = self.backlog.pop_front() {
                if self.last.is_some_and(|l| ev.id <= l) {
                    continue;
                }
                self.last = Some(ev.id);
                self.done = TERMINAL_EVENTS.contains(&ev.kind.as_str());
                let event = Event::default()
                    .id(ev.id.to_string())
                    .event(ev.kind.clone())
                    .data(ev.data.to_string());
                return Some((Ok(event), self));
            }
            let received = tokio::select! {
                r = self.rx.recv() => r,
                _ = self.stopping.wait_for(|s| *s) => return None,
            };
            match received {
                Ok(ev) if ev.job_id == self.job_id => self.backlog.push_back(ev),
                Ok(_) => {}
                Err(broadcast::error::RecvError::Lagged(_)) => {
                    match backlog(&self.queue, self.job_id, self.last).await {
                        Ok(b) => self.backlog = b,
                        Err(e) => {
                            tracing::warn!(error = %e, "job event backlog");
                            return None;
                        }
                    }
                }
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        }
    }
}
