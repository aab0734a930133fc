//! Cone constraints: create, list, get, update, delete.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use capgrasp_store::constraints::{self, Constraint, ConstraintUpdate, Frame, NewConstraint};
use capgrasp_store::{Page, Role, objects};
use serde::Deserialize;

use super::PageParams;
use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::{ApiError, ApiResult};
use crate::extract::{ApiJson, ApiPath, ApiQuery};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/constraints", get(list).post(create))
        .route(
            "/constraints/{id}",
            get(get_one).patch(update).delete(delete),
        )
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateConstraint {
    /// The object the cone belongs to; its project is the constraint's project.
    pub object_id: Option<i64>,
    /// Required when `object_id` is left out.
    pub project_id: Option<i64>,
    #[serde(default)]
    pub name: String,
    /// Approach axis (normalised on input).
    pub axis: [f64; 3],
    /// 0 < half-angle <= 180 degrees.
    pub half_angle_deg: f64,
    #[serde(default)]
    pub frame: Frame,
}

#[utoipa::path(post, path = "/api/v1/constraints", tag = "constraints", request_body = CreateConstraint,
    responses((status = 201, body = Constraint), (status = 422, body = crate::error::Problem)))]
pub async fn create(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(req): ApiJson<CreateConstraint>,
) -> ApiResult<(StatusCode, Json<Constraint>)> {
    let project_id = match (req.object_id, req.project_id) {
        (Some(object_id), p) => {
            let object = objects::get_object(&state.db, object_id).await?;
            who.require(&state, object.project_id, Role::Viewer, "object")
                .await?;
            if p.is_some_and(|p| p != object.project_id) {
                return Err(ApiError::unprocessable(
                    "project_id is not the object's project",
                ));
            }
            object.project_id
        }
        (None, Some(p)) => p,
        (None, None) => return Err(ApiError::unprocessable("give object_id or project_id")),
    };
    who.require(&state, project_id, Role::Annotator, "project")
        .await?;
    let name = if req.name.trim().is_empty() {
        format!("cone {:.0} deg", req.half_angle_deg)
    } else {
        req.name.trim().to_string()
    };
    let c = constraints::create(
        &state.db,
        &NewConstraint {
            project_id,
            object_id: req.object_id,
            name,
            axis: req.axis,
            half_angle_deg: req.half_angle_deg,
            frame: req.frame,
            created_by: Some(who.user.id),
        },
    )
    .await?;
    Ok((StatusCode::CREATED, Json(c)))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    pub project_id: Option<i64>,
    pub object_id: Option<i64>,
    pub cursor: Option<String>,
    pub limit: Option<i64>,
}

#[utoipa::path(get, path = "/api/v1/constraints", tag = "constraints", params(ListParams),
    responses((status = 200, body = Page<Constraint>)))]
pub async fn list(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiQuery(q): ApiQuery<ListParams>,
) -> ApiResult<Json<Page<Constraint>>> {
    let page = PageParams {
        cursor: q.cursor,
        limit: q.limit,
    }
    .request()?;
    super::FilterIds {
        project_id: q.project_id,
        object_id: q.object_id,
        ..Default::default()
    }
    .check(&state, &who)
    .await?;
    Ok(Json(
        constraints::list(&state.db, who.scope(), q.project_id, q.object_id, &page).await?,
    ))
}

async fn visible(state: &AppState, who: &Principal, id: i64, min: Role) -> ApiResult<Constraint> {
    let c = constraints::get(&state.db, id).await?;
    who.require(state, c.project_id, min, "constraint").await?;
    Ok(c)
}

#[utoipa::path(get, path = "/api/v1/constraints/{id}", tag = "constraints", params(("id" = i64, Path)),
    responses((status = 200, body = Constraint), (status = 404, body = crate::error::Problem)))]
pub async fn get_one(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<Constraint>> {
    Ok(Json(visible(&state, &who, id, Role::Viewer).await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateConstraint {
    pub name: Option<String>,
    pub axis: Option<[f64; 3]>,
    pub half_angle_deg: Option<f64>,
    pub frame: Option<Frame>,
}

#[utoipa::path(patch, path = "/api/v1/constraints/{id}", tag = "constraints", params(("id" = i64, Path)),
    request_body = UpdateConstraint, responses((status = 200, body = Constraint)))]
pub async fn update(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<UpdateConstraint>,
) -> ApiResult<Json<Constraint>> {
    visible(&state, &who, id, Role::Annotator).await?;
    let change = ConstraintUpdate {
        name: req.name,
        axis: req.axis,
        half_angle_deg: req.half_angle_deg,
        frame: req.frame,
    };
    Ok(Json(
        constraints::update(&state.db, id, &change, who.user.id).await?,
    ))
}

/// Delete a constraint; grasp sets sampled with it keep their grasps.
#[utoipa::path(delete, path = "/api/v1/constraints/{id}", tag = "constraints", params(("id" = i64, Path)),
    responses((status = 204, description = "deleted")))]
pub async fn delete(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<StatusCode> {
    visible(&state, &who, id, Role::Annotator).await?;
    constraints::delete(&state.db, id, who.user.id).await?;
    Ok(StatusCode::NO_CONTENT)
}
