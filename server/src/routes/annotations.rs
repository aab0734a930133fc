//! Annotations on grasps: create, list, get, update, delete.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use capgrasp_store::annotations::{self, Annotation, AnnotationFilter, Label};
use capgrasp_store::{Page, Role, grasp_sets};
use serde::Deserialize;

use super::PageParams;
use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::{ApiError, ApiResult};
use crate::extract::{ApiJson, ApiPath, ApiQuery};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/annotations", get(list).post(create))
        .route(
            "/annotations/{id}",
            get(get_one).patch(update).delete(delete),
        )
        .route("/grasps/{id}/annotations", post(create_on_grasp))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateAnnotation {
    pub grasp_id: i64,
    pub label: Label,
    #[serde(default)]
    pub comment: String,
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AnnotationBody {
    pub label: Label,
    #[serde(default)]
    pub comment: String,
}

async fn annotate(
    state: &AppState,
    who: &Principal,
    grasp_id: i64,
    label: Label,
    comment: &str,
) -> ApiResult<(StatusCode, Json<Annotation>)> {
    let (project_id, _) = grasp_sets::project_of_grasp(&state.db, grasp_id).await?;
    who.require(state, project_id, Role::Annotator, "grasp")
        .await?;
    let a = annotations::create(&state.db, grasp_id, label, comment, who.user.id).await?;
    Ok((StatusCode::CREATED, Json(a)))
}

/// Label a grasp good / bad / unsure.
#[utoipa::path(post, path = "/api/v1/annotations", tag = "annotations", request_body = CreateAnnotation,
    responses((status = 201, body = Annotation), (status = 403, body = crate::error::Problem)))]
pub async fn create(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(req): ApiJson<CreateAnnotation>,
) -> ApiResult<(StatusCode, Json<Annotation>)> {
    annotate(&state, &who, req.grasp_id, req.label, &req.comment).await
}

/// The same as `POST /api/v1/annotations` with the grasp in the path.
#[utoipa::path(post, path = "/api/v1/grasps/{id}/annotations", tag = "annotations",
    params(("id" = i64, Path)), request_body = AnnotationBody,
    responses((status = 201, body = Annotation)))]
pub async fn create_on_grasp(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<AnnotationBody>,
) -> ApiResult<(StatusCode, Json<Annotation>)> {
    annotate(&state, &who, id, req.label, &req.comment).await
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    pub project_id: Option<i64>,
    pub grasp_set_id: Option<i64>,
    pub grasp_id: Option<i64>,
    pub author_id: Option<i64>,
    pub cursor: Option<String>,
    pub limit: Option<i64>,
}

#[utoipa::path(get, path = "/api/v1/annotations", tag = "annotations", params(ListParams),
    responses((status = 200, body = Page<Annotation>)))]
pub async fn list(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiQuery(q): ApiQuery<ListParams>,
) -> ApiResult<Json<Page<Annotation>>> {
    let page = PageParams {
        cursor: q.cursor,
        limit: q.limit,
    }
    .request()?;
    super::FilterIds {
        project_id: q.project_id,
        grasp_set_id: q.grasp_set_id,
        grasp_id: q.grasp_id,
        ..Default::default()
    }
    .check(&state, &who)
    .await?;
    let filter = AnnotationFilter {
        project_id: q.project_id,
        grasp_set_id: q.grasp_set_id,
        grasp_id: q.grasp_id,
        author_id: q.author_id,
    };
    Ok(Json(
        annotations::list(&state.db, who.scope(), &filter, &page).await?,
    ))
}

async fn visible(
    state: &AppState,
    who: &Principal,
    id: i64,
    min: Role,
) -> ApiResult<(Annotation, Role)> {
    let a = annotations::get(&state.db, id).await?;
    let role = who.require(state, a.project_id, min, "annotation").await?;
    Ok((a, role))
}

/// Only the author or a project admin changes an annotation.
fn check_owner(who: &Principal, a: &Annotation, role: Role) -> ApiResult<()> {
    if a.author_id == Some(who.user.id) || role == Role::Admin {
        Ok(())
    } else {
        Err(ApiError::forbidden(
            "only its author or a project admin changes an annotation",
        ))
    }
}

#[utoipa::path(get, path = "/api/v1/annotations/{id}", tag = "annotations", params(("id" = i64, Path)),
    responses((status = 200, body = Annotation), (status = 404, body = crate::error::Problem)))]
pub async fn get_one(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<Annotation>> {
    Ok(Json(visible(&state, &who, id, Role::Viewer).await?.0))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateAnnotation {
    pub label: Option<Label>,
    pub comment: Option<String>,
}

#[utoipa::path(patch, path = "/api/v1/annotations/{id}", tag = "annotations", params(("id" = i64, Path)),
    request_body = UpdateAnnotation, responses((status = 200, body = Annotation)))]
pub async fn update(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<UpdateAnnotation>,
) -> ApiResult<Json<Annotation>> {
    let (a, role) = visible(&state, &who, id, Role::Annotator).await?;
    check_owner(&who, &a, role)?;
    Ok(Json(
        annotations::update(
            &state.db,
            id,
            req.label,
            req.comment.as_deref(),
            who.user.id,
        )
        .await?,
    ))
}

#[utoipa::path(delete, path = "/api/v1/annotations/{id}", tag = "annotations", params(("id" = i64, Path)),
    responses((status = 204, description = "deleted")))]
pub async fn delete(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<StatusCode> {
    let (a, role) = visible(&state, &who, id, Role::Annotator).await?;
    check_owner(&who, &a, role)?;
    annotations::delete(&state.db, id, who.user.id).await?;
    Ok(StatusCode::NO_CONTENT)
}
