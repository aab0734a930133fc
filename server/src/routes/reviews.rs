//! Reviews of grasp sets: each one moves the set's review state (reviewers only).

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use capgrasp_store::grasp_sets::{self, ReviewState};
use capgrasp_store::reviews::{self, Review, Verdict};
use capgrasp_store::{Page, Role};
use serde::Deserialize;

use super::PageParams;
use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::{ApiError, ApiResult};
use crate::extract::{ApiJson, ApiPath, ApiQuery};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/reviews", get(list).post(create))
        .route("/reviews/{id}", get(get_one).patch(update))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateReview {
    pub grasp_set_id: i64,
    /// The state the set moves to; `rejected` needs a `comment` as the reason.
    pub state: ReviewState,
    #[serde(default)]
    pub verdict: Verdict,
    #[serde(default)]
    pub comment: String,
}

#[utoipa::path(post, path = "/api/v1/reviews", tag = "reviews", request_body = CreateReview,
    responses((status = 201, body = Review), (status = 403, body = crate::error::Problem)))]
pub async fn create(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(req): ApiJson<CreateReview>,
) -> ApiResult<(StatusCode, Json<Review>)> {
    let set = grasp_sets::get_grasp_set(&state.db, req.grasp_set_id).await?;
    who.require(&state, set.project_id, Role::Reviewer, "grasp set")
        .await?;
    let r = reviews::create(
        &state.db,
        set.id,
        req.state,
        req.verdict,
        &req.comment,
        who.user.id,
    )
    .await?;
    Ok((StatusCode::CREATED, Json(r)))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    pub project_id: Option<i64>,
    pub grasp_set_id: Option<i64>,
    pub cursor: Option<String>,
    pub limit: Option<i64>,
}

#[utoipa::path(get, path = "/api/v1/reviews", tag = "reviews", params(ListParams),
    responses((status = 200, body = Page<Review>)))]
pub async fn list(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiQuery(q): ApiQuery<ListParams>,
) -> ApiResult<Json<Page<Review>>> {
    let page = PageParams {
        cursor: q.cursor,
        limit: q.limit,
    }
    .request()?;
    super::FilterIds {
        project_id: q.project_id,
        grasp_set_id: q.grasp_set_id,
        ..Default::default()
    }
    .check(&state, &who)
    .await?;
    Ok(Json(
        reviews::list(&state.db, who.scope(), q.project_id, q.grasp_set_id, &page).await?,
    ))
}

async fn visible(state: &AppState, who: &Principal, id: i64, min: Role) -> ApiResult<Review> {
    let r = reviews::get(&state.db, id).await?;
    who.require(state, r.project_id, min, "review").await?;
    Ok(r)
}

#[utoipa::path(get, path = "/api/v1/reviews/{id}", tag = "reviews", params(("id" = i64, Path)),
    responses((status = 200, body = Review), (status = 404, body = crate::error::Problem)))]
pub async fn get_one(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<Review>> {
    Ok(Json(visible(&state, &who, id, Role::Viewer).await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateReview {
    pub verdict: Option<Verdict>,
    pub comment: Option<String>,
}

/// Edit one's own review's verdict or comment.
#[utoipa::path(patch, path = "/api/v1/reviews/{id}", tag = "reviews", params(("id" = i64, Path)),
    request_body = UpdateReview, responses((status = 200, body = Review)))]
pub async fn update(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<UpdateReview>,
) -> ApiResult<Json<Review>> {
    let r = visible(&state, &who, id, Role::Reviewer).await?;
    if r.reviewer_id != Some(who.user.id) {
        return Err(ApiError::forbidden("only the reviewer edits a review"));
    }
    Ok(Json(
        reviews::update(&state.db, id, req.verdict, req.comment.as_deref()).await?,
    ))
}
