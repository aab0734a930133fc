//! Grasp sets (one sampling, refinement, evaluation or hand-made result) and their grasps.

use capgrasp_models::{Cone, Grasp};
use serde::{Deserialize, Serialize};
use sqlx::sqlite::SqliteRow;
use sqlx::{FromRow, Row, SqliteConnection};

use crate::page::{Page, PageRequest};
use crate::text::{self, TextKind};
use crate::{Db, Scope, StoreError};

/// Where a grasp set is in team review.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, sqlx::Type, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
#[sqlx(rename_all = "snake_case")]
pub enum ReviewState {
    #[default]
    Unreviewed,
    InReview,
    Accepted,
    Rejected,
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct Method {
    pub name: String,
    pub description: String,
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct GraspSet {
    pub id: i64,
    pub project_id: i64,
    pub object_id: i64,
    pub constraint_id: Option<i64>,
    pub name: String,
    pub method: String,
    /// The sampler / evaluator parameters used.
    #[schema(value_type = Object)]
    #[sqlx(json)]
    pub params: serde_json::Value,
    pub job_id: Option<String>,
    /// True when the producing job was cancelled part-way.
    pub partial: bool,
    pub grasp_count: i64,
    pub review_state: ReviewState,
    pub review_reason: Option<String>,
    pub created_by: Option<i64>,
    pub created_at: String,
    pub updated_at: String,
    /// The cone the set was sampled for, as it was then (kept when its constraint is
    /// edited or deleted later); `null` for sets made without one.
    #[sqlx(json(nullable))]
    pub cone: Option<ConeSnapshot>,
}

/// An approach cone as a grasp set recorded it: unit axis in the object's frame and
/// half-angle in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ConeSnapshot {
    pub axis: [f64; 3],
    pub half_angle_deg: f64,
}

impl ConeSnapshot {
    pub fn of(cone: &Cone) -> Self {
        let a = cone.axis();
        Self {
            axis: [a.x, a.y, a.z],
            // The cone keeps radians; the degrees a user typed come back exactly once the
            // conversion's last-bit error (30 -> 29.999999999999996) is rounded away.
            half_angle_deg: (cone.half_angle_deg() * 1e9).round() / 1e9,
        }
    }

    pub fn cone(&self) -> Result<Cone, StoreError> {
        crate::constraints::checked_cone(self.axis, self.half_angle_deg)
    }
}

const SET_COLUMNS: &str = "id, project_id, object_id, constraint_id, name, method, params, job_id, \
    partial, grasp_count, review_state, review_reason, created_by, created_at, updated_at, \
    CASE WHEN cone_half_angle_deg IS NULL THEN NULL ELSE json_object( \
        'axis', json_array(cone_axis_x, cone_axis_y, cone_axis_z), \
        'half_angle_deg', cone_half_angle_deg) END AS cone";

/// A stored grasp: pose `{q: [w,x,y,z], p: [x,y,z]}` in the object's frame.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct GraspRecord {
    pub id: i64,
    pub grasp_set_id: i64,
    /// Position within its set.
    pub idx: i64,
    /// Rotation quaternion w, x, y, z.
    pub q: [f64; 4],
    /// Position in metres.
    pub p: [f64; 3],
    pub score: Option<f64>,
    pub in_cone: Option<bool>,
    /// Angle between the approach direction and the cone axis, degrees.
    pub cone_angle_deg: Option<f64>,
    #[schema(value_type = Option<Object>)]
    pub sim_outcome: Option<serde_json::Value>,
}

impl FromRow<'_, SqliteRow> for GraspRecord {
    fn from_row(r: &SqliteRow) -> Result<Self, sqlx::Error> {
        let sim: Option<String> = r.try_get("sim_outcome")?;
        Ok(Self {
            id: r.try_get("id")?,
            grasp_set_id: r.try_get("grasp_set_id")?,
            idx: r.try_get("idx")?,
            q: [
                r.try_get("qw")?,
                r.try_get("qx")?,
                r.try_get("qy")?,
                r.try_get("qz")?,
            ],
            p: [r.try_get("px")?, r.try_get("py")?, r.try_get("pz")?],
            score: r.try_get("score")?,
            in_cone: r.try_get("in_cone")?,
            cone_angle_deg: r.try_get("cone_angle_deg")?,
            sim_outcome: sim
                .map(|s| serde_json::from_str(&s))
                .transpose()
                .map_err(|e| sqlx::Error::Decode(Box::new(e)))?,
        })
    }
}

const GRASP_COLUMNS: &str = "id, grasp_set_id, idx, qw, qx, qy, qz, px, py, pz, score, in_cone, cone_angle_deg, sim_outcome";

/// A grasp to store. `in_cone` / `cone_angle_deg` left as None are computed from the
/// set's cone snapshot when it has one.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct NewGrasp {
    /// Rotation quaternion w, x, y, z (normalised on input).
    pub q: [f64; 4],
    /// Position in metres.
    pub p: [f64; 3],
    #[serde(default)]
    pub score: Option<f64>,
    #[serde(default)]
    pub in_cone: Option<bool>,
    #[serde(default)]
    pub cone_angle_deg: Option<f64>,
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub sim_outcome: Option<serde_json::Value>,
}

impl NewGrasp {
    /// A grasp with nothing known about it but its pose.
    pub fn from_pose(pose: &Grasp) -> Self {
        Self {
            q: pose.wxyz(),
            p: pose.position_array(),
            score: None,
            in_cone: None,
            cone_angle_deg: None,
            sim_outcome: None,
        }
    }

    /// The validated pose.
    pub fn pose(&self) -> Result<Grasp, StoreError> {
        Grasp::from_wxyz(self.q, self.p).map_err(|e| StoreError::Invalid(e.to_string()))
    }
}

#[derive(Debug, Clone)]
pub struct NewGraspSet {
    pub project_id: i64,
    pub object_id: i64,
    pub constraint_id: Option<i64>,
    /// The cone the grasps were made for. None with a `constraint_id`: the constraint's
    /// cone at insertion is recorded.
    pub cone: Option<Cone>,
    pub name: String,
    pub method: String,
    pub params: serde_json::Value,
    pub job_id: Option<String>,
    pub partial: bool,
    pub created_by: Option<i64>,
}

#[derive(Debug, Clone, Default)]
pub struct GraspSetFilter {
    pub project_id: Option<i64>,
    pub object_id: Option<i64>,
    pub method: Option<String>,
    pub review_state: Option<ReviewState>,
    pub job_id: Option<String>,
}

pub async fn methods(db: &Db) -> Result<Vec<Method>, StoreError> {
    Ok(
        sqlx::query_as::<_, Method>("SELECT name, description FROM methods ORDER BY name")
            .fetch_all(db)
            .await?,
    )
}

/// Register a method name if it is not yet known (idempotent), inside the caller's
/// transaction: for producers that store sets under a name of their own, such as the
/// `refine` job (`method = "refine"`).
pub async fn ensure_method(
    conn: &mut SqliteConnection,
    name: &str,
    description: &str,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO methods (name, description) VALUES (?, ?) ON CONFLICT (name) DO NOTHING",
    )
    .bind(name)
    .bind(description)
    .execute(&mut *conn)
    .await?;
    Ok(())
}

/// The cone of a constraint, read inside the caller's transaction.
async fn cone_of(conn: &mut SqliteConnection, constraint_id: i64) -> Result<Cone, StoreError> {
    let row: Option<(f64, f64, f64, f64)> = sqlx::query_as(
        "SELECT axis_x, axis_y, axis_z, half_angle_deg FROM constraints WHERE id = ?",
    )
    .bind(constraint_id)
    .fetch_optional(&mut *conn)
    .await?;
    let (x, y, z, deg) = row.ok_or(StoreError::NotFound("constraint"))?;
    crate::constraints::checked_cone([x, y, z], deg)
}

fn checked_pose(g: &NewGrasp, i: usize) -> Result<Grasp, StoreError> {
    let pose =
        Grasp::from_wxyz(g.q, g.p).map_err(|e| StoreError::Invalid(format!("grasp {i}: {e}")))?;
    if g.score.is_some_and(|s| !s.is_finite()) {
        return Err(StoreError::Invalid(format!(
            "grasp {i} has a non-finite score"
        )));
    }
    Ok(pose)
}

/// Append grasps to a set inside the caller's transaction, numbering them after the
/// set's last one, and keep `grasp_count` in step. Returns the ids in order.
pub async fn append_grasps(
    conn: &mut SqliteConnection,
    grasp_set_id: i64,
    grasps: &[NewGrasp],
) -> Result<Vec<i64>, StoreError> {
    type SetCone = (Option<f64>, Option<f64>, Option<f64>, Option<f64>, i64);
    let (x, y, z, deg, next_idx): SetCone = sqlx::query_as(
        "SELECT s.cone_axis_x, s.cone_axis_y, s.cone_axis_z, s.cone_half_angle_deg,
                COALESCE((SELECT MAX(idx) + 1 FROM grasps WHERE grasp_set_id = s.id), 0)
         FROM grasp_sets s WHERE s.id = ?",
    )
    .bind(grasp_set_id)
    .fetch_optional(&mut *conn)
    .await?
    .ok_or(StoreError::NotFound("grasp set"))?;
    let cone = match (x, y, z, deg) {
        (Some(x), Some(y), Some(z), Some(deg)) => {
            Some(crate::constraints::checked_cone([x, y, z], deg)?)
        }
        _ => None,
    };
    let mut ids = Vec::with_capacity(grasps.len());
    for (i, g) in grasps.iter().enumerate() {
        let pose = checked_pose(g, i)?;
        if let Some(outcome) = &g.sim_outcome {
            text::check_json(&format!("grasp {i}'s sim_outcome"), outcome)?;
        }
        let approach = pose.approach().into_inner();
        let angle = g
            .cone_angle_deg
            .or_else(|| cone.map(|c| c.angle_to(&approach).to_degrees()));
        let in_cone = g.in_cone.or_else(|| cone.map(|c| c.contains(&approach)));
        let q = pose.wxyz();
        let p = pose.position_array();
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO grasps (grasp_set_id, idx, qw, qx, qy, qz, px, py, pz, score, in_cone,
                cone_angle_deg, sim_outcome)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(grasp_set_id)
        .bind(next_idx + i as i64)
        .bind(q[0])
        .bind(q[1])
        .bind(q[2])
        .bind(q[3])
        .bind(p[0])
        .bind(p[1])
        .bind(p[2])
        .bind(g.score)
        .bind(in_cone)
        .bind(angle)
        .bind(g.sim_outcome.as_ref().map(|v| v.to_string()))
        .fetch_one(&mut *conn)
        .await?;
        ids.push(id);
    }
    sqlx::query("UPDATE grasp_sets SET grasp_count = grasp_count + ?, updated_at = ? WHERE id = ?")
        .bind(grasps.len() as i64)
        .bind(crate::now())
        .bind(grasp_set_id)
        .execute(&mut *conn)
        .await?;
    Ok(ids)
}

/// Insert a grasp set with its grasps inside the caller's transaction (a job stores its
/// results in the same transaction that marks it done).
pub async fn insert_grasp_set(
    conn: &mut SqliteConnection,
    new: &NewGraspSet,
    grasps: &[NewGrasp],
) -> Result<GraspSet, StoreError> {
    text::check("the grasp set's name", TextKind::Name, &new.name)?;
    text::check("the method", TextKind::Label, &new.method)?;
    text::check_json("params", &new.params)?;
    let known: Option<String> = sqlx::query_scalar("SELECT name FROM methods WHERE name = ?")
        .bind(&new.method)
        .fetch_optional(&mut *conn)
        .await?;
    if known.is_none() {
        return Err(StoreError::Invalid(format!(
            "unknown method {:?}",
            new.method
        )));
    }
    let cone = match (new.cone, new.constraint_id) {
        (Some(c), _) => Some(c),
        (None, Some(id)) => Some(cone_of(conn, id).await?),
        (None, None) => None,
    };
    let snap = cone.as_ref().map(ConeSnapshot::of);
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO grasp_sets (project_id, object_id, constraint_id, name, method, params,
            job_id, partial, created_by, cone_axis_x, cone_axis_y, cone_axis_z,
            cone_half_angle_deg)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
    )
    .bind(new.project_id)
    .bind(new.object_id)
    .bind(new.constraint_id)
    .bind(&new.name)
    .bind(&new.method)
    .bind(new.params.to_string())
    .bind(&new.job_id)
    .bind(new.partial)
    .bind(new.created_by)
    .bind(snap.map(|c| c.axis[0]))
    .bind(snap.map(|c| c.axis[1]))
    .bind(snap.map(|c| c.axis[2]))
    .bind(snap.map(|c| c.half_angle_deg))
    .fetch_one(&mut *conn)
    .await?;
    append_grasps(conn, id, grasps).await?;
    crate::activity::record(
        conn,
        Some(new.project_id),
        new.created_by,
        "grasp_set.created",
        "grasp_set",
        Some(id),
        serde_json::json!({"method": new.method, "grasps": grasps.len()}),
    )
    .await?;
    let sql = format!("SELECT {SET_COLUMNS} FROM grasp_sets WHERE id = ?");
    Ok(sqlx::query_as::<_, GraspSet>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_one(&mut *conn)
        .await?)
}

/// [`insert_grasp_set`] in its own write transaction.
pub async fn create_grasp_set(
    db: &Db,
    new: &NewGraspSet,
    grasps: &[NewGrasp],
) -> Result<GraspSet, StoreError> {
    let mut tx = crate::begin_immediate(db).await?;
    let set = insert_grasp_set(&mut tx, new, grasps).await?;
    tx.commit().await?;
    Ok(set)
}

/// Add grasps (e.g. placed by hand) to an existing set in one transaction.
pub async fn add_grasps(
    db: &Db,
    grasp_set_id: i64,
    grasps: &[NewGrasp],
) -> Result<Vec<GraspRecord>, StoreError> {
    let mut tx = crate::begin_immediate(db).await?;
    let ids = append_grasps(&mut tx, grasp_set_id, grasps).await?;
    tx.commit().await?;
    let mut out = Vec::with_capacity(ids.len());
    for id in ids {
        out.push(get_grasp(db, id).await?);
    }
    Ok(out)
}

pub async fn get_grasp_set(db: &Db, id: i64) -> Result<GraspSet, StoreError> {
    let sql = format!("SELECT {SET_COLUMNS} FROM grasp_sets WHERE id = ?");
    sqlx::query_as::<_, GraspSet>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("grasp set"))
}

pub async fn list_grasp_sets(
    db: &Db,
    scope: Scope,
    filter: &GraspSetFilter,
    page: &PageRequest,
) -> Result<Page<GraspSet>, StoreError> {
    let sql = format!(
        "SELECT {SET_COLUMNS} FROM grasp_sets
         WHERE id < ?1
           AND (?2 IS NULL OR project_id = ?2)
           AND (?3 IS NULL OR project_id IN (SELECT project_id FROM project_members WHERE user_id = ?3))
           AND (?4 IS NULL OR object_id = ?4)
           AND (?5 IS NULL OR method = ?5)
           AND (?6 IS NULL OR review_state = ?6)
           AND (?7 IS NULL OR job_id = ?7)
         ORDER BY id DESC LIMIT ?8"
    );
    let rows = sqlx::query_as::<_, GraspSet>(sqlx::AssertSqlSafe(sql))
        .bind(page.before_id())
        .bind(filter.project_id)
        .bind(scope.member_filter())
        .bind(filter.object_id)
        .bind(filter.method.as_deref())
        .bind(filter.review_state)
        .bind(filter.job_id.as_deref())
        .bind(page.fetch())
        .fetch_all(db)
        .await?;
    Ok(Page::from_rows(rows, page, |s| s.id))
}

/// Every grasp of a set in sampling order.
pub async fn grasps_of(db: &Db, grasp_set_id: i64) -> Result<Vec<GraspRecord>, StoreError> {
    let sql = format!("SELECT {GRASP_COLUMNS} FROM grasps WHERE grasp_set_id = ? ORDER BY idx");
    Ok(sqlx::query_as::<_, GraspRecord>(sqlx::AssertSqlSafe(sql))
        .bind(grasp_set_id)
        .fetch_all(db)
        .await?)
}

pub async fn get_grasp(db: &Db, id: i64) -> Result<GraspRecord, StoreError> {
    let sql = format!("SELECT {GRASP_COLUMNS} FROM grasps WHERE id = ?");
    sqlx::query_as::<_, GraspRecord>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("grasp"))
}

/// Changes to a grasp set; `None` keeps the stored value.
#[derive(Debug, Clone, Default)]
pub struct GraspSetUpdate {
    pub name: Option<String>,
    pub params: Option<serde_json::Value>,
}

pub async fn update_grasp_set(
    db: &Db,
    id: i64,
    change: &GraspSetUpdate,
    user_id: i64,
) -> Result<GraspSet, StoreError> {
    text::check_opt(
        "the grasp set's name",
        TextKind::Name,
        change.name.as_deref(),
    )?;
    if let Some(params) = &change.params {
        text::check_json("params", params)?;
    }
    let mut tx = crate::begin_immediate(db).await?;
    let sql = format!(
        "UPDATE grasp_sets SET name = COALESCE(?, name), params = COALESCE(?, params),
            updated_at = ? WHERE id = ? RETURNING {SET_COLUMNS}"
    );
    let set = sqlx::query_as::<_, GraspSet>(sqlx::AssertSqlSafe(sql))
        .bind(change.name.as_deref())
        .bind(change.params.as_ref().map(|p| p.to_string()))
        .bind(crate::now())
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or(StoreError::NotFound("grasp set"))?;
    crate::activity::record(
        &mut tx,
        Some(set.project_id),
        Some(user_id),
        "grasp_set.updated",
        "grasp_set",
        Some(id),
        serde_json::json!({}),
    )
    .await?;
    tx.commit().await?;
    Ok(set)
}

/// Changes to a grasp (evaluation results, re-scoring); `None` keeps the stored value.
#[derive(Debug, Clone, Default)]
pub struct GraspUpdate {
    pub score: Option<f64>,
    pub sim_outcome: Option<serde_json::Value>,
}

pub async fn update_grasp(
    conn: &mut SqliteConnection,
    id: i64,
    change: &GraspUpdate,
) -> Result<(), StoreError> {
    if change.score.is_some_and(|s| !s.is_finite()) {
        return Err(StoreError::Invalid("score must be a finite number".into()));
    }
    if let Some(outcome) = &change.sim_outcome {
        text::check_json("sim_outcome", outcome)?;
    }
    let done = sqlx::query(
        "UPDATE grasps SET score = COALESCE(?, score), sim_outcome = COALESCE(?, sim_outcome)
         WHERE id = ?",
    )
    .bind(change.score)
    .bind(change.sim_outcome.as_ref().map(|v| v.to_string()))
    .bind(id)
    .execute(conn)
    .await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound("grasp"));
    }
    Ok(())
}

/// The project a grasp belongs to, through its set.
pub async fn project_of_grasp(db: &Db, grasp_id: i64) -> Result<(i64, i64), StoreError> {
    sqlx::query_as(
        "SELECT s.project_id, s.id FROM grasps g JOIN grasp_sets s ON s.id = g.grasp_set_id
         WHERE g.id = ?",
    )
    .bind(grasp_id)
    .fetch_optional(db)
    .await?
    .ok_or(StoreError::NotFound("grasp"))
}
