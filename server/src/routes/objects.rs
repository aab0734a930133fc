//! Scans: multipart upload streamed to the blob store, listing, metadata, the original
//! file, the viewer cloud (little-endian f32 xyz) and (soft) deletion.

use axum::Json;
use axum::Router;
use axum::body::Body;
use axum::extract::multipart::MultipartError;
use axum::extract::{Multipart, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use capgrasp_scan::{Limits, ReadOptions, Scan, ScanError};
use capgrasp_store::blobs::BlobWriter;
use capgrasp_store::objects::{self, BoundingBox, NewObject, Object, ObjectFilter};
use capgrasp_store::{Page, Role};
use serde::Deserialize;

use super::PageParams;
use crate::app::AppState;
use crate::auth::Auth;
use crate::error::{ApiError, ApiResult};
use crate::extract::{ApiJson, ApiPath, ApiQuery};

/// Points kept in the viewer cloud of a mesh (sampled over its surface).
pub const MESH_VIEW_POINTS: usize = 4096;
/// A point cloud is kept whole up to this many points, thinned evenly above.
pub const MAX_VIEW_POINTS: usize = 2_000_000;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/objects", get(list).post(upload))
        .route("/objects/{id}", get(get_one).patch(update).delete(delete))
        .route("/objects/{id}/original", get(original))
        .route("/objects/{id}/cloud", get(cloud))
}

/// The multipart form of an upload.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub struct UploadForm {
    /// The scan: PLY, PCD, OBJ, STL or XYZ/CSV.
    #[schema(value_type = String, format = Binary)]
    pub file: Vec<u8>,
    /// Display name (the file name when left out).
    pub name: Option<String>,
    /// Metres per file unit (default 1; 0.001 for millimetres).
    pub scale: Option<f64>,
    /// Project id or name (the caller's first writable project when left out).
    pub project: Option<String>,
}

fn multipart_error(e: MultipartError, limit: u64) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::too_large(limit)
    } else {
        ApiError::bad_request(format!("malformed multipart body: {}", e.body_text()))
    }
}

/// Upload a scan (multipart field `file`; optional `name`, `scale`, `project`).
#[utoipa::path(post, path = "/api/v1/objects", tag = "objects",
    request_body(content = UploadForm, content_type = "multipart/form-data"),
    responses((status = 201, body = Object),
        (status = 413, description = "larger than the upload limit", body = crate::error::Problem),
        (status = 422, description = "the file is not a readable scan", body = crate::error::Problem)))]
pub async fn upload(
    State(state): State<AppState>,
    Auth(who): Auth,
    mut form: Multipart,
) -> ApiResult<(StatusCode, Json<Object>)> {
    let limit = state.config.max_upload_bytes;
    let mut file: Option<(BlobWriter, String)> = None;
    let mut name = None;
    let mut scale = None;
    let mut project = None;
    while let Some(mut field) = form
        .next_field()
        .await
        .map_err(|e| multipart_error(e, limit))?
    {
        let field_name = field.name().unwrap_or_default().to_string();
        match field_name.as_str() {
            "file" => {
                let file_name = field.file_name().unwrap_or("upload").to_string();
                let mut w = state.blobs.writer().await.map_err(ApiError::internal)?;
                while let Some(chunk) =
                    field.chunk().await.map_err(|e| multipart_error(e, limit))?
                {
                    if w.size() + chunk.len() as u64 > limit {
                        return Err(ApiError::too_large(limit));
                    }
                    w.write(&chunk).await.map_err(ApiError::internal)?;
                }
                file = Some((w, file_name));
            }
            "name" => name = Some(field.text().await.map_err(|e| multipart_error(e, limit))?),
            "scale" => {
                let text = field.text().await.map_err(|e| multipart_error(e, limit))?;
                let value: f64 = text.trim().parse().map_err(|_| {
                    ApiError::unprocessable(format!("scale {text:?} is not a number"))
                })?;
                // The same range the reader enforces, before the file is parsed.
                if !(value >= f32::MIN_POSITIVE as f64 && value <= f32::MAX as f64) {
                    return Err(ScanError::InvalidScale(value).into());
                }
                scale = Some(value);
            }
            "project" | "project_id" => {
                project = Some(field.text().await.map_err(|e| multipart_error(e, limit))?)
            }
            other => {
                return Err(ApiError::unprocessable(format!(
                    "unknown form field {other:?} (expected file, name, scale, project)"
                )));
            }
        }
    }
    let (writer, file_name) =
        file.ok_or_else(|| ApiError::unprocessable("the form has no `file` field"))?;
    if writer.size() == 0 {
        return Err(ApiError::unprocessable("the uploaded file is empty"));
    }
    let project_id = match project.as_deref().map(str::trim).filter(|p| !p.is_empty()) {
        Some(p) => super::project_by_ref(&state, p).await?,
        None => super::default_project(&state, &who, Role::Annotator).await?,
    };
    who.require(&state, project_id, Role::Annotator, "project")
        .await?;
    let name = name
        .map(|n| n.trim().to_string())
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| file_name.clone());
    let object = ingest(
        &state,
        writer,
        &file_name,
        name,
        scale.unwrap_or(1.0),
        project_id,
        Some(who.user.id),
    )
    .await?;
    Ok((StatusCode::CREATED, Json(object)))
}

/// Parse a fully written upload (from its temp file, in a parse slot), then make its
/// blob durable and record the object. A file that does not parse never becomes a blob
/// or a row. With every slot taken for `config.parse_wait`, the upload gets 503.
pub async fn ingest(
    state: &AppState,
    mut writer: BlobWriter,
    file_name: &str,
    name: String,
    scale: f64,
    project_id: i64,
    created_by: Option<i64>,
) -> ApiResult<Object> {
    writer.flush().await.map_err(ApiError::internal)?;
    let path = writer.temp_path().to_path_buf();
    let options = ReadOptions {
        scale,
        limits: Limits {
            max_bytes: state.config.max_upload_bytes,
            ..Limits::default()
        },
        drop_non_finite: true,
        ..ReadOptions::default()
    };
    let hint = file_name.to_string();
    let wait = state.config.parse_wait;
    let slot = tokio::time::timeout(wait, state.parses.clone().acquire_owned())
        .await
        .map_err(|_| {
            ApiError::busy(
                format!(
                    "every parse slot ({}) stayed busy for {} s; retry the upload later",
                    state.config.max_concurrent_parses,
                    wait.as_secs_f64()
                ),
                wait.as_secs().max(1),
            )
        })?
        .map_err(ApiError::internal)?;
    let parsed = tokio::task::spawn_blocking(move || -> ApiResult<(Scan, Vec<[f32; 3]>)> {
        let _slot = slot;
        let scan = capgrasp_scan::read_path_named(&path, Some(&hint), &options)?;
        let cloud = viewer_cloud(&scan);
        Ok((scan, cloud))
    })
    .await
    .map_err(ApiError::internal)??;
    let (scan, cloud) = parsed;
    let blob = writer
        .finish(&state.blobs)
        .await
        .map_err(ApiError::internal)?;
    let (lo, hi) = scan.bbox();
    let new = NewObject {
        project_id,
        name,
        format: scan.format.name().to_ascii_lowercase(),
        sha256: blob.sha256,
        size_bytes: blob.size as i64,
        scale: scan.scale,
        point_count: scan.points.len() as i64,
        triangle_count: scan.triangles.len() as i64,
        bbox: BoundingBox {
            min: [lo.x as f64, lo.y as f64, lo.z as f64],
            max: [hi.x as f64, hi.y as f64, hi.z as f64],
        },
        created_by,
        cloud,
    };
    Ok(objects::insert_object(&state.db, &new).await?)
}

/// The cloud the viewer shows: a surface sample of a mesh, the points of a cloud.
fn viewer_cloud(scan: &Scan) -> Vec<[f32; 3]> {
    let points = if scan.is_mesh() {
        scan.to_cloud(MESH_VIEW_POINTS, 0).points
    } else {
        let stride = scan.points.len().div_ceil(MAX_VIEW_POINTS).max(1);
        scan.points.iter().step_by(stride).copied().collect()
    };
    points.iter().map(|p| [p.x, p.y, p.z]).collect()
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    pub project_id: Option<i64>,
    /// ply, pcd, obj, stl or xyz.
    pub format: Option<String>,
    /// Case-insensitive part of the name.
    pub q: Option<String>,
    /// Include soft-deleted objects.
    #[serde(default)]
    pub include_deleted: bool,
    pub cursor: Option<String>,
    pub limit: Option<i64>,
}

/// Objects in the caller's projects, newest first.
#[utoipa::path(get, path = "/api/v1/objects", tag = "objects", params(ListParams),
    responses((status = 200, body = Page<Object>)))]
pub async fn list(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiQuery(q): ApiQuery<ListParams>,
) -> ApiResult<Json<Page<Object>>> {
    let page = PageParams {
        cursor: q.cursor,
        limit: q.limit,
    }
    .request()?;
    if let Some(p) = q.project_id {
        who.require(&state, p, Role::Viewer, "project").await?;
    }
    let filter = ObjectFilter {
        project_id: q.project_id,
        format: q.format,
        name_contains: q.q,
        include_deleted: q.include_deleted,
    };
    Ok(Json(
        objects::list_objects(&state.db, who.scope(), &filter, &page).await?,
    ))
}

/// An object the caller may see (deleted ones included: their grasps stay reviewable).
async fn visible(
    state: &AppState,
    who: &crate::auth::Principal,
    id: i64,
    min: Role,
) -> ApiResult<Object> {
    let object = objects::get_object(&state.db, id).await?;
    who.require(state, object.project_id, min, "object").await?;
    Ok(object)
}

#[utoipa::path(get, path = "/api/v1/objects/{id}", tag = "objects", params(("id" = i64, Path)),
    responses((status = 200, body = Object), (status = 404, body = crate::error::Problem)))]
pub async fn get_one(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<Object>> {
    Ok(Json(visible(&state, &who, id, Role::Viewer).await?))
}

/// The original file, byte for byte.
#[utoipa::path(get, path = "/api/v1/objects/{id}/original", tag = "objects", params(("id" = i64, Path)),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>)))]
pub async fn original(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Response> {
    let object = visible(&state, &who, id, Role::Viewer).await?;
    let file = tokio::fs::File::open(state.blobs.path_of(&object.sha256))
        .await
        .map_err(ApiError::internal)?;
    let stream = tokio_util::io::ReaderStream::new(file);
    let mut res = Body::from_stream(stream).into_response();
    let h = res.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/octet-stream"),
    );
    h.insert(
        header::CONTENT_LENGTH,
        HeaderValue::from(object.size_bytes as u64),
    );
    let safe: String = object
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{safe}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    h.insert(
        header::ETAG,
        HeaderValue::from_str(&format!("\"{}\"", object.sha256)).map_err(ApiError::internal)?,
    );
    Ok(res)
}

/// The normalised cloud: little-endian f32 x, y, z per point, metres.
#[utoipa::path(get, path = "/api/v1/objects/{id}/cloud", tag = "objects", params(("id" = i64, Path)),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>,
        description = "12 bytes per point; `X-Point-Count` says how many")))]
pub async fn cloud(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Response> {
    visible(&state, &who, id, Role::Viewer).await?;
    let bytes = objects::cloud_bytes(&state.db, id).await?;
    let count = bytes.len() / 12;
    let mut res = bytes.into_response();
    let h = res.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/octet-stream"),
    );
    h.insert("x-point-count", HeaderValue::from(count as u64));
    Ok(res)
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectUpdate {
    pub name: String,
}

/// Rename an object.
#[utoipa::path(patch, path = "/api/v1/objects/{id}", tag = "objects", params(("id" = i64, Path)),
    request_body = ObjectUpdate, responses((status = 200, body = Object)))]
pub async fn update(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<ObjectUpdate>,
) -> ApiResult<Json<Object>> {
    visible(&state, &who, id, Role::Annotator).await?;
    let name = req.name.trim();
    if name.is_empty() {
        return Err(ApiError::unprocessable("name must not be empty"));
    }
    Ok(Json(
        objects::rename_object(&state.db, id, name, who.user.id).await?,
    ))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct DeleteParams {
    /// Delete for good, with its grasp sets and (when unused) its file. Project admins only.
    #[serde(default)]
    pub purge: bool,
}

/// Soft-delete an object (hidden from listings, grasps kept), or purge it.
#[utoipa::path(delete, path = "/api/v1/objects/{id}", tag = "objects",
    params(("id" = i64, Path), DeleteParams), responses((status = 204, description = "deleted")))]
pub async fn delete(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<DeleteParams>,
) -> ApiResult<StatusCode> {
    if q.purge {
        visible(&state, &who, id, Role::Admin).await?;
        if let Some(sha) = objects::purge(&state.db, id, who.user.id).await? {
            state.blobs.remove(&sha).await.map_err(ApiError::internal)?;
        }
    } else {
        visible(&state, &who, id, Role::Annotator).await?;
        objects::soft_delete(&state.db, id, who.user.id).await?;
    }
    Ok(StatusCode::NO_CONTENT)
}
