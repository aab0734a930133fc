//! The REST API under `/api/v1`: one module per resource, thin handlers over the store
//! and job queue.

use axum::Router;
use axum::routing::{get, post};
use serde::Deserialize;

use crate::app::AppState;
use crate::auth::Principal;
use crate::error::{ApiError, ApiResult};
use capgrasp_store::{PageRequest, Role, projects};

pub mod accounts;
pub mod annotations;
pub mod benchmarks;
pub mod constraints;
pub mod grasp_sets;
pub mod health;
pub mod jobs;
pub mod objects;
pub mod reviews;

pub fn api_router() -> Router<AppState> {
    Router::new()
        .route("/health", get(health::health))
        .route("/openapi.json", get(crate::openapi::spec))
        .route("/auth/login", post(accounts::login))
        .route("/auth/logout", post(accounts::logout))
        .route("/auth/me", get(accounts::me))
        .route("/users", post(accounts::create_user))
        .route(
            "/tokens",
            post(accounts::create_token).get(accounts::list_tokens),
        )
        .route(
            "/tokens/{id}",
            axum::routing::delete(accounts::revoke_token),
        )
        .route(
            "/projects",
            get(accounts::list_projects).post(accounts::create_project),
        )
        .route("/projects/{id}", get(accounts::get_project))
        .route(
            "/projects/{id}/members",
            get(accounts::list_members).post(accounts::set_member),
        )
        .route("/projects/{id}/activity", get(accounts::activity))
        .route("/methods", get(grasp_sets::list_methods))
        .merge(objects::router())
        .merge(constraints::router())
        .merge(grasp_sets::router())
        .merge(annotations::router())
        .merge(reviews::router())
        .merge(jobs::router())
        .merge(benchmarks::router())
}

/// `?cursor=&limit=` of every listing.
#[derive(Debug, Clone, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageParams {
    /// The `next_cursor` of the previous page.
    pub cursor: Option<String>,
    /// Page size, 1-500 (default 50).
    pub limit: Option<i64>,
}

impl PageParams {
    pub fn request(&self) -> ApiResult<PageRequest> {
        PageRequest::new(self.cursor.as_deref(), self.limit).map_err(|e| {
            ApiError::new(
                axum::http::StatusCode::BAD_REQUEST,
                "invalid-query",
                "Invalid query parameters",
                e.to_string(),
            )
        })
    }
}

/// The project a new record goes into when the request names none: the caller's
/// oldest project where they may write.
pub async fn default_project(state: &AppState, who: &Principal, min: Role) -> ApiResult<i64> {
    let mine = projects::projects_of(&state.db, who.user.id).await?;
    mine.iter()
        .find(|p| p.role >= min)
        .map(|p| p.id)
        .ok_or_else(|| {
            ApiError::unprocessable(format!(
                "name a project: you have the {min} role in none of yours"
            ))
        })
}

/// A project given by id or by name (multipart forms send either).
pub async fn project_by_ref(state: &AppState, reference: &str) -> ApiResult<i64> {
    if let Ok(id) = reference.trim().parse::<i64>() {
        return Ok(id);
    }
    projects::find_project_by_name(&state.db, reference.trim())
        .await?
        .map(|p| p.id)
        .ok_or_else(|| ApiError::not_found("project"))
}

/// The ids a listing is narrowed by. Each must be visible to the caller: a listing
/// filtered by another project's id answers 404 as a request for that id would, not
/// an empty page.
#[derive(Debug, Clone, Copy, Default)]
pub struct FilterIds {
    pub project_id: Option<i64>,
    pub object_id: Option<i64>,
    pub grasp_set_id: Option<i64>,
    pub grasp_id: Option<i64>,
}

impl FilterIds {
    pub async fn check(self, state: &AppState, who: &Principal) -> ApiResult<()> {
        use capgrasp_store::{grasp_sets, objects};
        if let Some(p) = self.project_id {
            who.require(state, p, Role::Viewer, "project").await?;
        }
        if let Some(id) = self.object_id {
            let project = objects::get_object(&state.db, id).await?.project_id;
            who.require(state, project, Role::Viewer, "object").await?;
        }
        if let Some(id) = self.grasp_set_id {
            let project = grasp_sets::get_grasp_set(&state.db, id).await?.project_id;
            who.require(state, project, Role::Viewer, "grasp set")
                .await?;
        }
        if let Some(id) = self.grasp_id {
            let (project, _) = grasp_sets::project_of_grasp(&state.db, id).await?;
            who.require(state, project, Role::Viewer, "grasp").await?;
        }
        Ok(())
    }
}
