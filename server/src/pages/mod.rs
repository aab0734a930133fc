//! Server-rendered dashboards under `/dash`: methods comparison, runs, review and the
//! activity log. Askama templates (escaping on), plain forms with the session's CSRF
//! token, server-side pagination; JavaScript only for plot downloads as PNG.
//!
//! Every page resolves the caller with the API's [`Auth`] extractor and checks the
//! project role the matching API endpoint would ([`Principal::require`]).

use askama::Template;
use axum::Router;
use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::{get, post};
use capgrasp_store::{PageRequest, dashboards};
use serde::Deserialize;

use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::ApiError;

pub mod export;
pub mod format;
pub mod login;
pub mod methods;
pub mod plots;
pub mod review;
pub mod runs;

/// Every dashboard route; merged into the app's router.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/dash", get(|| async { Redirect::to("/dash/methods") }))
        .route("/dash/assets/dash.css", get(stylesheet))
        .route("/dash/assets/dash.js", get(script))
        .route("/dash/login", get(login::form).post(login::submit))
        .route("/dash/logout", post(login::logout))
        .route("/dash/methods", get(methods::page))
        .route("/dash/methods/table.csv", get(methods::table_csv))
        .route("/dash/methods/objects.csv", get(methods::objects_csv))
        .route("/dash/methods/curves.svg", get(methods::curves_svg))
        .route("/dash/methods/scatter.svg", get(methods::scatter_svg))
        .route("/dash/benchmark-runs", post(methods::register_run))
        .route("/dash/runs", get(runs::page))
        .route("/dash/runs/jobs.csv", get(runs::jobs_csv))
        .route("/dash/runs/sets.csv", get(runs::sets_csv))
        .route("/dash/runs/benchmarks.csv", get(runs::benchmarks_csv))
        .route("/dash/runs/compare", get(runs::compare))
        .route("/dash/runs/compare.csv", get(runs::compare_csv))
        .route("/dash/review", get(review::queue))
        .route("/dash/review/queue.csv", get(review::queue_csv))
        .route("/dash/review/sets/{id}", get(review::set_page))
        .route("/dash/review/sets/{id}/state", post(review::change_state))
        .route("/dash/review/sets/{id}/comment", post(review::comment))
        .route("/dash/review/annotations/{id}/vote", post(review::vote))
        .route("/dash/activity", get(review::activity))
        .route("/dash/activity.csv", get(review::activity_csv))
}

async fn stylesheet() -> Response {
    static_asset(
        "text/css; charset=utf-8",
        include_str!("../../templates/dash.css"),
    )
}

async fn script() -> Response {
    static_asset(
        "text/javascript; charset=utf-8",
        include_str!("../../templates/dash.js"),
    )
}

fn static_asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "public, max-age=3600"),
        ],
        body,
    )
        .into_response()
}

/// The signed-in caller of a page. Without credentials a browser is sent to the login
/// page (and back afterwards); other failures render an error page.
pub struct PageUser(pub Principal);

impl FromRequestParts<AppState> for PageUser {
    type Rejection = Response;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Response> {
        match Auth::from_request_parts(parts, state).await {
            Ok(Auth(p)) => Ok(Self(p)),
            Err(e)
                if e.status == StatusCode::UNAUTHORIZED
                    && parts.method == Method::GET
                    && !parts.headers.contains_key(header::AUTHORIZATION) =>
            {
                let next = parts
                    .uri
                    .path_and_query()
                    .map_or("/dash", |p| p.as_str())
                    .to_string();
                Err(
                    Redirect::to(&format!("/dash/login?next={}", format::url_encode(&next)))
                        .into_response(),
                )
            }
            Err(e) => Err(PageError(e).into_response()),
        }
    }
}

/// An [`ApiError`] rendered as an HTML page with the same status code.
#[derive(Debug)]
pub struct PageError(pub ApiError);

pub type PageResult<T> = Result<T, PageError>;

impl From<ApiError> for PageError {
    fn from(e: ApiError) -> Self {
        Self(e)
    }
}

impl From<capgrasp_store::StoreError> for PageError {
    fn from(e: capgrasp_store::StoreError) -> Self {
        Self(e.into())
    }
}

#[derive(Template)]
#[template(path = "dash/error.html")]
struct ErrorPage<'a> {
    status: u16,
    title: &'a str,
    detail: &'a str,
}

impl IntoResponse for PageError {
    fn into_response(self) -> Response {
        let page = ErrorPage {
            status: self.0.status.as_u16(),
            title: &self.0.title,
            detail: &self.0.detail,
        };
        let retry_after = self.0.retry_after;
        let mut res = match page.render() {
            Ok(html) => (
                self.0.status,
                [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
                html,
            )
                .into_response(),
            Err(_) => return self.0.into_response(),
        };
        if let Some(secs) = retry_after {
            res.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(secs));
        }
        res
    }
}

/// The top bar every page shows: who is signed in, their CSRF token for forms, the
/// projects they can pick.
#[derive(Debug, Clone)]
pub struct Nav {
    pub user: String,
    pub csrf: String,
    pub active: &'static str,
    pub projects: Vec<(i64, String)>,
}

impl Nav {
    pub async fn new(state: &AppState, who: &Principal, active: &'static str) -> PageResult<Self> {
        Ok(Self {
            user: who.user.username.clone(),
            csrf: who.csrf_token.clone().unwrap_or_default(),
            active,
            projects: dashboards::visible_projects(&state.db, who.scope()).await?,
        })
    }
}

/// Optional query values arrive as strings (an empty select sends `x=`): parse them
/// here so a bad value is a clear 400 and an empty one means "any".
pub fn opt_i64(name: &str, v: &Option<String>) -> PageResult<Option<i64>> {
    match v.as_deref().map(str::trim) {
        None | Some("") => Ok(None),
        Some(s) => s.parse().map(Some).map_err(|_| {
            PageError(ApiError::bad_request(format!(
                "{name} must be an integer, got {s:?}"
            )))
        }),
    }
}

pub fn opt_f64(name: &str, v: &Option<String>) -> PageResult<Option<f64>> {
    match v.as_deref().map(str::trim) {
        None | Some("") => Ok(None),
        Some(s) => s
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .map(Some)
            .ok_or_else(|| {
                PageError(ApiError::bad_request(format!(
                    "{name} must be a number, got {s:?}"
                )))
            }),
    }
}

pub fn opt_str(v: &Option<String>) -> Option<String> {
    v.as_deref()
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::to_string)
}

/// A page of a keyset listing: `cursor` (the last id of the previous page) and `limit`.
pub fn page_request(
    cursor: &Option<String>,
    limit: &Option<String>,
    default: i64,
) -> PageResult<PageRequest> {
    let limit = opt_i64("limit", limit)?.unwrap_or(default);
    PageRequest::new(opt_str(cursor).as_deref(), Some(limit))
        .map_err(|e| PageError(ApiError::bad_request(e.to_string())))
}

/// The project a page is narrowed to: checked to be visible to the caller (404 as in
/// the API otherwise).
pub async fn checked_project(
    state: &AppState,
    who: &Principal,
    project: Option<i64>,
) -> PageResult<Option<i64>> {
    if let Some(p) = project {
        who.require(state, p, capgrasp_store::Role::Viewer, "project")
            .await?;
    }
    Ok(project)
}

/// A downloadable file response.
pub fn download(content_type: &'static str, filename: &str, body: String) -> Response {
    let disposition = HeaderValue::from_str(&format!("attachment; filename=\"{filename}\""))
        .unwrap_or_else(|_| HeaderValue::from_static("attachment"));
    let mut res = (StatusCode::OK, [(header::CONTENT_TYPE, content_type)], body).into_response();
    res.headers_mut()
        .insert(header::CONTENT_DISPOSITION, disposition);
    res
}

/// The hidden field every unsafe form carries.
#[derive(Debug, Deserialize)]
pub struct CsrfField {
    #[serde(default)]
    pub csrf_token: String,
}

/// A form post must echo the session's CSRF token (bearer-token callers have none).
pub fn check_csrf(who: &Principal, token: &str) -> PageResult<()> {
    if who.csrf_token.is_some() && token.is_empty() {
        return Err(PageError(ApiError::forbidden(
            "the form is missing its CSRF token; reload the page",
        )));
    }
    who.check_form_csrf(token)?;
    Ok(())
}
