//! Scanned objects: metadata rows, the original file as a blob, and the normalised cloud
//! (little-endian f32 xyz in metres) the viewer and samplers read.

use serde::Serialize;
use sqlx::sqlite::SqliteRow;
use sqlx::{FromRow, Row};

use crate::page::{Page, PageRequest};
use crate::text::{self, TextKind};
use crate::{Db, Scope, StoreError};

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct BoundingBox {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Object {
    pub id: i64,
    pub project_id: i64,
    pub name: String,
    /// File format of the original (ply, pcd, obj, stl, xyz, csv).
    pub format: String,
    /// sha256 (hex) of the original file.
    pub sha256: String,
    pub size_bytes: i64,
    /// Metres per file unit.
    pub scale: f64,
    /// Points in the original file (vertices for a mesh).
    pub point_count: i64,
    pub triangle_count: i64,
    /// The original is a triangle mesh (not only points).
    pub has_mesh: bool,
    /// In metres (after `scale`).
    pub bbox: BoundingBox,
    pub created_by: Option<i64>,
    pub created_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deleted_at: Option<String>,
}

impl FromRow<'_, SqliteRow> for Object {
    fn from_row(r: &SqliteRow) -> Result<Self, sqlx::Error> {
        Ok(Self {
            id: r.try_get("id")?,
            project_id: r.try_get("project_id")?,
            name: r.try_get("name")?,
            format: r.try_get("format")?,
            sha256: r.try_get("sha256")?,
            size_bytes: r.try_get("size_bytes")?,
            scale: r.try_get("scale")?,
            point_count: r.try_get("point_count")?,
            triangle_count: r.try_get("triangle_count")?,
            has_mesh: r.try_get::<i64, _>("triangle_count")? > 0,
            bbox: BoundingBox {
                min: [
                    r.try_get("bbox_min_x")?,
                    r.try_get("bbox_min_y")?,
                    r.try_get("bbox_min_z")?,
                ],
                max: [
                    r.try_get("bbox_max_x")?,
                    r.try_get("bbox_max_y")?,
                    r.try_get("bbox_max_z")?,
                ],
            },
            created_by: r.try_get("created_by")?,
            created_at: r.try_get("created_at")?,
            deleted_at: r.try_get("deleted_at")?,
        })
    }
}

const COLUMNS: &str = "id, project_id, name, format, sha256, size_bytes, scale, point_count, \
    triangle_count, bbox_min_x, bbox_min_y, bbox_min_z, bbox_max_x, bbox_max_y, bbox_max_z, \
    created_by, created_at, deleted_at";

/// What an upload produced, ready to be recorded.
#[derive(Debug, Clone)]
pub struct NewObject {
    pub project_id: i64,
    pub name: String,
    pub format: String,
    pub sha256: String,
    pub size_bytes: i64,
    pub scale: f64,
    pub point_count: i64,
    pub triangle_count: i64,
    pub bbox: BoundingBox,
    pub created_by: Option<i64>,
    /// xyz triples in metres; stored as little-endian f32.
    pub cloud: Vec<[f32; 3]>,
}

/// Listing filters; all optional.
#[derive(Debug, Clone, Default)]
pub struct ObjectFilter {
    pub project_id: Option<i64>,
    pub format: Option<String>,
    /// Case-insensitive substring of the name.
    pub name_contains: Option<String>,
    pub include_deleted: bool,
}

/// Encode points as the wire/database format: little-endian f32 x, y, z.
pub fn encode_cloud(points: &[[f32; 3]]) -> Vec<u8> {
    let mut out = Vec::with_capacity(points.len() * 12);
    for p in points {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    out
}

/// Decode the format written by [`encode_cloud`].
pub fn decode_cloud(bytes: &[u8]) -> Vec<[f32; 3]> {
    bytes
        .chunks_exact(12)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect()
}

/// Record an object whose blob is already durable, with its cloud, in one transaction.
pub async fn insert_object(db: &Db, new: &NewObject) -> Result<Object, StoreError> {
    text::check("the object's name", TextKind::Name, &new.name)?;
    text::check("the object's format", TextKind::Label, &new.format)?;
    let mut tx = crate::begin_immediate(db).await?;
    let sql = format!(
        "INSERT INTO objects (project_id, name, format, sha256, size_bytes, scale, point_count,
            triangle_count, bbox_min_x, bbox_min_y, bbox_min_z, bbox_max_x, bbox_max_y, bbox_max_z,
            created_by)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING {COLUMNS}"
    );
    let object = sqlx::query_as::<_, Object>(sqlx::AssertSqlSafe(sql))
        .bind(new.project_id)
        .bind(&new.name)
        .bind(&new.format)
        .bind(&new.sha256)
        .bind(new.size_bytes)
        .bind(new.scale)
        .bind(new.point_count)
        .bind(new.triangle_count)
        .bind(new.bbox.min[0])
        .bind(new.bbox.min[1])
        .bind(new.bbox.min[2])
        .bind(new.bbox.max[0])
        .bind(new.bbox.max[1])
        .bind(new.bbox.max[2])
        .bind(new.created_by)
        .fetch_one(&mut *tx)
        .await?;
    sqlx::query("INSERT INTO object_clouds (object_id, point_count, points) VALUES (?, ?, ?)")
        .bind(object.id)
        .bind(new.cloud.len() as i64)
        .bind(encode_cloud(&new.cloud))
        .execute(&mut *tx)
        .await?;
    crate::activity::record(
        &mut tx,
        Some(new.project_id),
        new.created_by,
        "object.created",
        "object",
        Some(object.id),
        serde_json::json!({"name": new.name, "format": new.format}),
    )
    .await?;
    tx.commit().await?;
    Ok(object)
}

/// An object by id, deleted ones included (callers decide what a deleted one means).
pub async fn get_object(db: &Db, id: i64) -> Result<Object, StoreError> {
    let sql = format!("SELECT {COLUMNS} FROM objects WHERE id = ?");
    sqlx::query_as::<_, Object>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("object"))
}

/// Objects visible in `scope`, newest first.
pub async fn list_objects(
    db: &Db,
    scope: Scope,
    filter: &ObjectFilter,
    page: &PageRequest,
) -> Result<Page<Object>, StoreError> {
    let sql = format!(
        "SELECT {COLUMNS} FROM objects
         WHERE id < ?1
           AND (?2 IS NULL OR project_id = ?2)
           AND (?3 IS NULL OR project_id IN (SELECT project_id FROM project_members WHERE user_id = ?3))
           AND (?4 IS NULL OR format = ?4)
           AND (?5 IS NULL OR instr(lower(name), lower(?5)) > 0)
           AND (?6 = 1 OR deleted_at IS NULL)
         ORDER BY id DESC LIMIT ?7"
    );
    let rows = sqlx::query_as::<_, Object>(sqlx::AssertSqlSafe(sql))
        .bind(page.before_id())
        .bind(filter.project_id)
        .bind(scope.member_filter())
        .bind(filter.format.as_deref())
        .bind(filter.name_contains.as_deref())
        .bind(filter.include_deleted)
        .bind(page.fetch())
        .fetch_all(db)
        .await?;
    Ok(Page::from_rows(rows, page, |o| o.id))
}

pub async fn rename_object(
    db: &Db,
    id: i64,
    name: &str,
    user_id: i64,
) -> Result<Object, StoreError> {
    text::check("the object's name", TextKind::Name, name)?;
    let mut tx = crate::begin_immediate(db).await?;
    let sql = format!("UPDATE objects SET name = ? WHERE id = ? RETURNING {COLUMNS}");
    let object = sqlx::query_as::<_, Object>(sqlx::AssertSqlSafe(sql))
        .bind(name)
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or(StoreError::NotFound("object"))?;
    crate::activity::record(
        &mut tx,
        Some(object.project_id),
        Some(user_id),
        "object.renamed",
        "object",
        Some(id),
        serde_json::json!({"name": name}),
    )
    .await?;
    tx.commit().await?;
    Ok(object)
}

/// The stored cloud as little-endian f32 xyz bytes.
pub async fn cloud_bytes(db: &Db, object_id: i64) -> Result<Vec<u8>, StoreError> {
    sqlx::query_scalar("SELECT points FROM object_clouds WHERE object_id = ?")
        .bind(object_id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("object cloud"))
}

/// The stored cloud as points (metres).
pub async fn cloud(db: &Db, object_id: i64) -> Result<Vec<[f32; 3]>, StoreError> {
    Ok(decode_cloud(&cloud_bytes(db, object_id).await?))
}

/// Hide an object from listings; its grasp sets stay for review history.
pub async fn soft_delete(db: &Db, id: i64, user_id: i64) -> Result<(), StoreError> {
    let mut tx = crate::begin_immediate(db).await?;
    let project_id: Option<i64> = sqlx::query_scalar(
        "UPDATE objects SET deleted_at = ? WHERE id = ? AND deleted_at IS NULL RETURNING project_id",
    )
    .bind(crate::now())
    .bind(id)
    .fetch_optional(&mut *tx)
    .await?;
    let Some(project_id) = project_id else {
        return Err(StoreError::NotFound("object"));
    };
    crate::activity::record(
        &mut tx,
        Some(project_id),
        Some(user_id),
        "object.deleted",
        "object",
        Some(id),
        serde_json::json!({}),
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// Delete an object with its grasp sets for good. Returns the sha256 of its blob when
/// no other object uses that blob any more, so the caller can remove the file.
pub async fn purge(db: &Db, id: i64, user_id: i64) -> Result<Option<String>, StoreError> {
    let mut tx = crate::begin_immediate(db).await?;
    let row: Option<(i64, String)> =
        sqlx::query_as("DELETE FROM objects WHERE id = ? RETURNING project_id, sha256")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
    let Some((project_id, sha)) = row else {
        return Err(StoreError::NotFound("object"));
    };
    let others: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM objects WHERE sha256 = ?")
        .bind(&sha)
        .fetch_one(&mut *tx)
        .await?;
    crate::activity::record(
        &mut tx,
        Some(project_id),
        Some(user_id),
        "object.purged",
        "object",
        Some(id),
        serde_json::json!({}),
    )
    .await?;
    tx.commit().await?;
    Ok((others == 0).then_some(sha))
}
