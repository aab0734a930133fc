//! Approach constraints: a named cone (axis + half-angle) in a frame, per project and
//! optionally tied to one object.

use capgrasp_models::Cone;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use sqlx::sqlite::SqliteRow;
use sqlx::{FromRow, Row};

use crate::page::{Page, PageRequest};
use crate::text::{self, TextKind};
use crate::{Db, Scope, StoreError};

/// The frame a cone axis is expressed in.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, sqlx::Type, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
#[sqlx(rename_all = "lowercase")]
pub enum Frame {
    /// The scan's own coordinates (default).
    #[default]
    Object,
    /// z-up world.
    World,
    /// y-up camera.
    Camera,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Constraint {
    pub id: i64,
    pub project_id: i64,
    pub object_id: Option<i64>,
    pub name: String,
    /// Unit approach axis.
    pub axis: [f64; 3],
    pub half_angle_deg: f64,
    pub frame: Frame,
    pub created_by: Option<i64>,
    pub created_at: String,
    pub updated_at: String,
}

impl Constraint {
    /// The cone this constraint describes.
    pub fn cone(&self) -> Result<Cone, StoreError> {
        Cone::from_degrees(Vector3::from(self.axis), self.half_angle_deg)
            .map_err(|e| StoreError::Invalid(e.to_string()))
    }
}

impl FromRow<'_, SqliteRow> for Constraint {
    fn from_row(r: &SqliteRow) -> Result<Self, sqlx::Error> {
        Ok(Self {
            id: r.try_get("id")?,
            project_id: r.try_get("project_id")?,
            object_id: r.try_get("object_id")?,
            name: r.try_get("name")?,
            axis: [
                r.try_get("axis_x")?,
                r.try_get("axis_y")?,
                r.try_get("axis_z")?,
            ],
            half_angle_deg: r.try_get("half_angle_deg")?,
            frame: r.try_get("frame")?,
            created_by: r.try_get("created_by")?,
            created_at: r.try_get("created_at")?,
            updated_at: r.try_get("updated_at")?,
        })
    }
}

const COLUMNS: &str = "id, project_id, object_id, name, axis_x, axis_y, axis_z, half_angle_deg, \
    frame, created_by, created_at, updated_at";

#[derive(Debug, Clone)]
pub struct NewConstraint {
    pub project_id: i64,
    pub object_id: Option<i64>,
    pub name: String,
    pub axis: [f64; 3],
    pub half_angle_deg: f64,
    pub frame: Frame,
    pub created_by: Option<i64>,
}

/// Changes to a constraint; `None` keeps the stored value.
#[derive(Debug, Clone, Default)]
pub struct ConstraintUpdate {
    pub name: Option<String>,
    pub axis: Option<[f64; 3]>,
    pub half_angle_deg: Option<f64>,
    pub frame: Option<Frame>,
}

/// Validate the cone (non-zero finite axis, 0 < half-angle <= 180) and normalise the axis.
pub fn checked_cone(axis: [f64; 3], half_angle_deg: f64) -> Result<Cone, StoreError> {
    Cone::from_degrees(Vector3::from(axis), half_angle_deg)
        .map_err(|e| StoreError::Invalid(format!("invalid cone: {e}")))
}

fn unit_axis(cone: &Cone) -> [f64; 3] {
    let a = cone.axis();
    [a.x, a.y, a.z]
}

pub async fn create(db: &Db, new: &NewConstraint) -> Result<Constraint, StoreError> {
    text::check("the constraint's name", TextKind::Name, &new.name)?;
    let cone = checked_cone(new.axis, new.half_angle_deg)?;
    let axis = unit_axis(&cone);
    let mut tx = crate::begin_immediate(db).await?;
    let sql = format!(
        "INSERT INTO constraints (project_id, object_id, name, axis_x, axis_y, axis_z,
            half_angle_deg, frame, created_by)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING {COLUMNS}"
    );
    let c = sqlx::query_as::<_, Constraint>(sqlx::AssertSqlSafe(sql))
        .bind(new.project_id)
        .bind(new.object_id)
        .bind(&new.name)
        .bind(axis[0])
        .bind(axis[1])
        .bind(axis[2])
        .bind(new.half_angle_deg)
        .bind(new.frame)
        .bind(new.created_by)
        .fetch_one(&mut *tx)
        .await?;
    crate::activity::record(
        &mut tx,
        Some(c.project_id),
        new.created_by,
        "constraint.created",
        "constraint",
        Some(c.id),
        serde_json::json!({"name": c.name}),
    )
    .await?;
    tx.commit().await?;
    Ok(c)
}

pub async fn get(db: &Db, id: i64) -> Result<Constraint, StoreError> {
    let sql = format!("SELECT {COLUMNS} FROM constraints WHERE id = ?");
    sqlx::query_as::<_, Constraint>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("constraint"))
}

pub async fn list(
    db: &Db,
    scope: Scope,
    project_id: Option<i64>,
    object_id: Option<i64>,
    page: &PageRequest,
) -> Result<Page<Constraint>, StoreError> {
    let sql = format!(
        "SELECT {COLUMNS} FROM constraints
         WHERE id < ?1
           AND (?2 IS NULL OR project_id = ?2)
           AND (?3 IS NULL OR project_id IN (SELECT project_id FROM project_members WHERE user_id = ?3))
           AND (?4 IS NULL OR object_id = ?4)
         ORDER BY id DESC LIMIT ?5"
    );
    let rows = sqlx::query_as::<_, Constraint>(sqlx::AssertSqlSafe(sql))
        .bind(page.before_id())
        .bind(project_id)
        .bind(scope.member_filter())
        .bind(object_id)
        .bind(page.fetch())
        .fetch_all(db)
        .await?;
    Ok(Page::from_rows(rows, page, |c| c.id))
}

pub async fn update(
    db: &Db,
    id: i64,
    change: &ConstraintUpdate,
    user_id: i64,
) -> Result<Constraint, StoreError> {
    text::check_opt(
        "the constraint's name",
        TextKind::Name,
        change.name.as_deref(),
    )?;
    let mut tx = crate::begin_immediate(db).await?;
    let sql = format!("SELECT {COLUMNS} FROM constraints WHERE id = ?");
    let current = sqlx::query_as::<_, Constraint>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or(StoreError::NotFound("constraint"))?;
    let cone = checked_cone(
        change.axis.unwrap_or(current.axis),
        change.half_angle_deg.unwrap_or(current.half_angle_deg),
    )?;
    let axis = unit_axis(&cone);
    let sql = format!(
        "UPDATE constraints SET name = ?, axis_x = ?, axis_y = ?, axis_z = ?, half_angle_deg = ?,
            frame = ?, updated_at = ? WHERE id = ? RETURNING {COLUMNS}"
    );
    let c = sqlx::query_as::<_, Constraint>(sqlx::AssertSqlSafe(sql))
        .bind(change.name.as_deref().unwrap_or(&current.name))
        .bind(axis[0])
        .bind(axis[1])
        .bind(axis[2])
        .bind(cone.half_angle_deg())
        .bind(change.frame.unwrap_or(current.frame))
        .bind(crate::now())
        .bind(id)
        .fetch_one(&mut *tx)
        .await?;
    crate::activity::record(
        &mut tx,
        Some(c.project_id),
        Some(user_id),
        "constraint.updated",
        "constraint",
        Some(id),
        serde_json::json!({}),
    )
    .await?;
    tx.commit().await?;
    Ok(c)
}

/// Delete a constraint; grasp sets that used it keep their grasps (the link is cleared).
pub async fn delete(db: &Db, id: i64, user_id: i64) -> Result<(), StoreError> {
    let mut tx = crate::begin_immediate(db).await?;
    let project_id: Option<i64> =
        sqlx::query_scalar("DELETE FROM constraints WHERE id = ? RETURNING project_id")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
    let Some(project_id) = project_id else {
        return Err(StoreError::NotFound("constraint"));
    };
    crate::activity::record(
        &mut tx,
        Some(project_id),
        Some(user_id),
        "constraint.deleted",
        "constraint",
        Some(id),
        serde_json::json!({}),
    )
    .await?;
    tx.commit().await?;
    Ok(())
}
