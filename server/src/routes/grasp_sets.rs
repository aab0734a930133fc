//! Grasp sets and their grasps: create (hand-made or imported results), list, get with
//! grasps, update, export as JSON or CSV; single grasps: get, update, add.

use std::collections::HashMap;
use std::fmt::Write as _;

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use capgrasp_store::annotations::{self, Annotation};
use capgrasp_store::constraints::{self, Constraint};
use capgrasp_store::grasp_sets::{
    self, ConeSnapshot, GraspRecord, GraspSet, GraspSetFilter, GraspSetUpdate, GraspUpdate, Method,
    NewGrasp, NewGraspSet, ReviewState,
};
use capgrasp_store::{Page, Role, objects};
use serde::{Deserialize, Serialize};

use super::PageParams;
use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::{ApiError, ApiResult};
use crate::extract::{ApiJson, ApiPath, ApiQuery};

/// Most grasps one request may create.
pub const MAX_GRASPS_PER_REQUEST: usize = 100_000;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/grasp-sets", get(list).post(create))
        .route("/grasp-sets/{id}", get(get_one).patch(update))
        .route("/grasp-sets/{id}/grasps", get(list_grasps).post(add_grasps))
        .route("/grasp-sets/{id}/export", get(export))
        .route("/grasps/{id}", get(get_grasp).patch(update_grasp))
}

/// The methods grasp sets can name.
#[utoipa::path(get, path = "/api/v1/methods", tag = "grasp-sets",
    responses((status = 200, body = [Method])))]
pub async fn list_methods(
    State(state): State<AppState>,
    Auth(_who): Auth,
) -> ApiResult<Json<Vec<Method>>> {
    Ok(Json(grasp_sets::methods(&state.db).await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateGraspSet {
    pub object_id: i64,
    pub constraint_id: Option<i64>,
    /// The cone the grasps were made for (an import that knows it); without it the set
    /// keeps its constraint's cone, if it names one.
    #[serde(default)]
    pub cone: Option<ConeSnapshot>,
    #[serde(default)]
    pub name: String,
    /// One of `GET /api/v1/methods` (`manual` for hand-placed grasps).
    pub method: String,
    #[serde(default)]
    #[schema(value_type = Object)]
    pub params: Option<serde_json::Value>,
    #[serde(default)]
    pub grasps: Vec<NewGrasp>,
}

#[utoipa::path(post, path = "/api/v1/grasp-sets", tag = "grasp-sets", request_body = CreateGraspSet,
    responses((status = 201, body = GraspSetDetail), (status = 422, body = crate::error::Problem)))]
pub async fn create(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(req): ApiJson<CreateGraspSet>,
) -> ApiResult<(StatusCode, Json<GraspSetDetail>)> {
    let object = objects::get_object(&state.db, req.object_id).await?;
    who.require(&state, object.project_id, Role::Annotator, "object")
        .await?;
    if let Some(cid) = req.constraint_id {
        let c = constraints::get(&state.db, cid).await?;
        if c.project_id != object.project_id {
            return Err(ApiError::not_found("constraint"));
        }
    }
    if req.grasps.len() > MAX_GRASPS_PER_REQUEST {
        return Err(ApiError::unprocessable(format!(
            "at most {MAX_GRASPS_PER_REQUEST} grasps per request"
        )));
    }
    let cone = req
        .cone
        .map(|c| c.cone())
        .transpose()
        .map_err(|e| ApiError::unprocessable(format!("cone: {e}")))?;
    let params = req.params.unwrap_or_else(|| serde_json::json!({}));
    if !params.is_object() {
        return Err(ApiError::unprocessable("params must be a JSON object"));
    }
    let set = grasp_sets::create_grasp_set(
        &state.db,
        &NewGraspSet {
            project_id: object.project_id,
            object_id: object.id,
            constraint_id: req.constraint_id,
            cone,
            name: req.name.trim().to_string(),
            method: req.method,
            params,
            job_id: None,
            partial: false,
            created_by: Some(who.user.id),
        },
        &req.grasps,
    )
    .await?;
    Ok((StatusCode::CREATED, Json(detail(&state, set).await?)))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    pub project_id: Option<i64>,
    pub object_id: Option<i64>,
    pub method: Option<String>,
    pub review_state: Option<ReviewState>,
    pub job_id: Option<String>,
    pub cursor: Option<String>,
    pub limit: Option<i64>,
}

/// Grasp sets in the caller's projects, newest first (without their grasps).
#[utoipa::path(get, path = "/api/v1/grasp-sets", tag = "grasp-sets", params(ListParams),
    responses((status = 200, body = Page<GraspSet>)))]
pub async fn list(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiQuery(q): ApiQuery<ListParams>,
) -> ApiResult<Json<Page<GraspSet>>> {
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
    let filter = GraspSetFilter {
        project_id: q.project_id,
        object_id: q.object_id,
        method: q.method,
        review_state: q.review_state,
        job_id: q.job_id,
    };
    Ok(Json(
        grasp_sets::list_grasp_sets(&state.db, who.scope(), &filter, &page).await?,
    ))
}

/// A grasp with the annotations made on it.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct GraspView {
    #[serde(flatten)]
    pub grasp: GraspRecord,
    pub annotations: Vec<Annotation>,
}

/// A grasp set with its constraint and every grasp.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct GraspSetDetail {
    #[serde(flatten)]
    pub set: GraspSet,
    pub constraint: Option<Constraint>,
    pub grasps: Vec<GraspView>,
}

async fn detail(state: &AppState, set: GraspSet) -> ApiResult<GraspSetDetail> {
    let constraint = match set.constraint_id {
        Some(id) => Some(constraints::get(&state.db, id).await?),
        None => None,
    };
    let mut by_grasp: HashMap<i64, Vec<Annotation>> = HashMap::new();
    for a in annotations::of_grasp_set(&state.db, set.id).await? {
        by_grasp.entry(a.grasp_id).or_default().push(a);
    }
    let grasps = grasp_sets::grasps_of(&state.db, set.id)
        .await?
        .into_iter()
        .map(|g| GraspView {
            annotations: by_grasp.remove(&g.id).unwrap_or_default(),
            grasp: g,
        })
        .collect();
    Ok(GraspSetDetail {
        set,
        constraint,
        grasps,
    })
}

async fn visible(state: &AppState, who: &Principal, id: i64, min: Role) -> ApiResult<GraspSet> {
    let set = grasp_sets::get_grasp_set(&state.db, id).await?;
    who.require(state, set.project_id, min, "grasp set").await?;
    Ok(set)
}

/// A grasp set with its grasps (and their annotations).
#[utoipa::path(get, path = "/api/v1/grasp-sets/{id}", tag = "grasp-sets", params(("id" = i64, Path)),
    responses((status = 200, body = GraspSetDetail), (status = 404, body = crate::error::Problem)))]
pub async fn get_one(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<GraspSetDetail>> {
    let set = visible(&state, &who, id, Role::Viewer).await?;
    Ok(Json(detail(&state, set).await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateGraspSet {
    pub name: Option<String>,
    #[schema(value_type = Option<Object>)]
    pub params: Option<serde_json::Value>,
}

/// Rename a set or replace its params (review state changes through reviews).
#[utoipa::path(patch, path = "/api/v1/grasp-sets/{id}", tag = "grasp-sets", params(("id" = i64, Path)),
    request_body = UpdateGraspSet, responses((status = 200, body = GraspSet)))]
pub async fn update(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<UpdateGraspSet>,
) -> ApiResult<Json<GraspSet>> {
    visible(&state, &who, id, Role::Annotator).await?;
    if req.params.as_ref().is_some_and(|p| !p.is_object()) {
        return Err(ApiError::unprocessable("params must be a JSON object"));
    }
    let change = GraspSetUpdate {
        name: req.name.map(|n| n.trim().to_string()),
        params: req.params,
    };
    Ok(Json(
        grasp_sets::update_grasp_set(&state.db, id, &change, who.user.id).await?,
    ))
}

#[utoipa::path(get, path = "/api/v1/grasp-sets/{id}/grasps", tag = "grasp-sets", params(("id" = i64, Path)),
    responses((status = 200, body = [GraspRecord])))]
pub async fn list_grasps(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<Vec<GraspRecord>>> {
    visible(&state, &who, id, Role::Viewer).await?;
    Ok(Json(grasp_sets::grasps_of(&state.db, id).await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AddGrasps {
    pub grasps: Vec<NewGrasp>,
}

/// Add grasps (e.g. placed by hand) to a set.
#[utoipa::path(post, path = "/api/v1/grasp-sets/{id}/grasps", tag = "grasp-sets", params(("id" = i64, Path)),
    request_body = AddGrasps, responses((status = 201, body = [GraspRecord])))]
pub async fn add_grasps(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<AddGrasps>,
) -> ApiResult<(StatusCode, Json<Vec<GraspRecord>>)> {
    visible(&state, &who, id, Role::Annotator).await?;
    if req.grasps.is_empty() || req.grasps.len() > MAX_GRASPS_PER_REQUEST {
        return Err(ApiError::unprocessable(format!(
            "send 1 to {MAX_GRASPS_PER_REQUEST} grasps"
        )));
    }
    let added = grasp_sets::add_grasps(&state.db, id, &req.grasps).await?;
    Ok((StatusCode::CREATED, Json(added)))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ExportParams {
    /// `json` (default) or `csv`.
    pub format: Option<String>,
}

/// Download a grasp set as JSON (the detail document) or CSV (one grasp per row).
#[utoipa::path(get, path = "/api/v1/grasp-sets/{id}/export", tag = "grasp-sets",
    params(("id" = i64, Path), ExportParams),
    responses((status = 200, description = "application/json or text/csv attachment")))]
pub async fn export(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<ExportParams>,
) -> ApiResult<Response> {
    let set = visible(&state, &who, id, Role::Viewer).await?;
    let (body, content_type, ext) = match q.format.as_deref().unwrap_or("json") {
        "json" => {
            let d = detail(&state, set).await?;
            (
                serde_json::to_vec_pretty(&d).map_err(ApiError::internal)?,
                "application/json",
                "json",
            )
        }
        "csv" => {
            let grasps = grasp_sets::grasps_of(&state.db, id).await?;
            (
                grasps_csv(&set, &grasps).into_bytes(),
                "text/csv; charset=utf-8",
                "csv",
            )
        }
        other => {
            return Err(ApiError::bad_request(format!(
                "format {other:?} is not one of json, csv"
            )));
        }
    };
    let mut res = body.into_response();
    let h = res.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"grasp-set-{id}.{ext}\""))
    {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(res)
}

/// One row per grasp; the simulated outcome is its JSON text, quoted.
pub fn grasps_csv(set: &GraspSet, grasps: &[GraspRecord]) -> String {
    let mut out = String::from(
        "grasp_set_id,grasp_id,idx,method,qw,qx,qy,qz,px,py,pz,score,in_cone,cone_angle_deg,sim_outcome\n",
    );
    let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
    for g in grasps {
        let sim = g
            .sim_outcome
            .as_ref()
            .map(|v| format!("\"{}\"", v.to_string().replace('"', "\"\"")))
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            set.id,
            g.id,
            g.idx,
            set.method,
            g.q[0],
            g.q[1],
            g.q[2],
            g.q[3],
            g.p[0],
            g.p[1],
            g.p[2],
            opt(g.score),
            g.in_cone.map(|b| b.to_string()).unwrap_or_default(),
            opt(g.cone_angle_deg),
            sim
        );
    }
    out
}

async fn visible_grasp(
    state: &AppState,
    who: &Principal,
    id: i64,
    min: Role,
) -> ApiResult<GraspRecord> {
    let (project_id, _) = grasp_sets::project_of_grasp(&state.db, id).await?;
    who.require(state, project_id, min, "grasp").await?;
    Ok(grasp_sets::get_grasp(&state.db, id).await?)
}

#[utoipa::path(get, path = "/api/v1/grasps/{id}", tag = "grasp-sets", params(("id" = i64, Path)),
    responses((status = 200, body = GraspView), (status = 404, body = crate::error::Problem)))]
pub async fn get_grasp(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<GraspView>> {
    let grasp = visible_grasp(&state, &who, id, Role::Viewer).await?;
    let annotations = annotations::list(
        &state.db,
        who.scope(),
        &annotations::AnnotationFilter {
            grasp_id: Some(id),
            ..Default::default()
        },
        &capgrasp_store::PageRequest::new(None, Some(capgrasp_store::page::MAX_LIMIT))?,
    )
    .await?
    .items;
    Ok(Json(GraspView { grasp, annotations }))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateGrasp {
    pub score: Option<f64>,
    #[schema(value_type = Option<Object>)]
    pub sim_outcome: Option<serde_json::Value>,
}

/// Record a score or simulated outcome for a grasp.
#[utoipa::path(patch, path = "/api/v1/grasps/{id}", tag = "grasp-sets", params(("id" = i64, Path)),
    request_body = UpdateGrasp, responses((status = 200, body = GraspRecord)))]
pub async fn update_grasp(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<UpdateGrasp>,
) -> ApiResult<Json<GraspRecord>> {
    visible_grasp(&state, &who, id, Role::Annotator).await?;
    let mut tx = capgrasp_store::begin_immediate(&state.db).await?;
    grasp_sets::update_grasp(
        &mut tx,
        id,
        &GraspUpdate {
            score: req.score,
            sim_outcome: req.sim_outcome,
        },
    )
    .await?;
    tx.commit()
        .await
        .map_err(capgrasp_store::StoreError::from)?;
    Ok(Json(grasp_sets::get_grasp(&state.db, id).await?))
}
