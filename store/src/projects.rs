//! Projects, their members and the per-project roles that gate every endpoint.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use sqlx::FromRow;

use crate::text::TextKind;
use crate::{Db, StoreError};

/// A member's role in one project; each role can do everything the ones before it can.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    sqlx::Type,
    utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
#[sqlx(rename_all = "lowercase")]
pub enum Role {
    /// Reads everything in the project.
    Viewer,
    /// Uploads scans, creates constraints, runs jobs, annotates grasps.
    Annotator,
    /// Also reviews grasp sets.
    Reviewer,
    /// Also manages members and purges data.
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Viewer => "viewer",
            Self::Annotator => "annotator",
            Self::Reviewer => "reviewer",
            Self::Admin => "admin",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Role {
    type Err = StoreError;
    fn from_str(s: &str) -> Result<Self, StoreError> {
        match s {
            "viewer" => Ok(Self::Viewer),
            "annotator" => Ok(Self::Annotator),
            "reviewer" => Ok(Self::Reviewer),
            "admin" => Ok(Self::Admin),
            other => Err(StoreError::Invalid(format!(
                "unknown role {other:?} (viewer, annotator, reviewer, admin)"
            ))),
        }
    }
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct Project {
    pub id: i64,
    pub name: String,
    pub description: String,
    pub created_at: String,
}

/// A project as one user sees it: with their role.
#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct ProjectWithRole {
    pub id: i64,
    pub name: String,
    pub description: String,
    pub created_at: String,
    pub role: Role,
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct Member {
    pub user_id: i64,
    pub username: String,
    pub role: Role,
    pub added_at: String,
}

pub async fn create_project(
    db: &Db,
    name: &str,
    description: &str,
    owner: i64,
) -> Result<Project, StoreError> {
    let name = name.trim();
    if name.is_empty() || name.len() > 200 {
        return Err(StoreError::Invalid(
            "project name must be 1-200 characters".into(),
        ));
    }
    crate::text::check("the project's name", TextKind::Name, name)?;
    crate::text::check(
        "the project's description",
        TextKind::Description,
        description,
    )?;
    let mut tx = crate::begin_immediate(db).await?;
    let project = sqlx::query_as::<_, Project>(
        "INSERT INTO projects (name, description, created_by) VALUES (?, ?, ?)
         RETURNING id, name, description, created_at",
    )
    .bind(name)
    .bind(description)
    .bind(owner)
    .fetch_one(&mut *tx)
    .await
    .map_err(|e| {
        let e = StoreError::from(e);
        if e.is_unique_violation() {
            StoreError::Conflict(format!("a project named {name:?} exists"))
        } else {
            e
        }
    })?;
    sqlx::query("INSERT INTO project_members (project_id, user_id, role) VALUES (?, ?, 'admin')")
        .bind(project.id)
        .bind(owner)
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(project)
}

pub async fn get_project(db: &Db, id: i64) -> Result<Project, StoreError> {
    sqlx::query_as::<_, Project>(
        "SELECT id, name, description, created_at FROM projects WHERE id = ?",
    )
    .bind(id)
    .fetch_optional(db)
    .await?
    .ok_or(StoreError::NotFound("project"))
}

pub async fn find_project_by_name(db: &Db, name: &str) -> Result<Option<Project>, StoreError> {
    Ok(sqlx::query_as::<_, Project>(
        "SELECT id, name, description, created_at FROM projects WHERE name = ?",
    )
    .bind(name)
    .fetch_optional(db)
    .await?)
}

/// The role `user_id` has in `project_id`, or None when they are not a member.
pub async fn role_of(db: &Db, project_id: i64, user_id: i64) -> Result<Option<Role>, StoreError> {
    Ok(
        sqlx::query_scalar("SELECT role FROM project_members WHERE project_id = ? AND user_id = ?")
            .bind(project_id)
            .bind(user_id)
            .fetch_optional(db)
            .await?,
    )
}

/// The projects `user_id` belongs to, oldest first.
pub async fn projects_of(db: &Db, user_id: i64) -> Result<Vec<ProjectWithRole>, StoreError> {
    Ok(sqlx::query_as::<_, ProjectWithRole>(
        "SELECT p.id, p.name, p.description, p.created_at, m.role
         FROM projects p JOIN project_members m ON m.project_id = p.id
         WHERE m.user_id = ? ORDER BY p.id",
    )
    .bind(user_id)
    .fetch_all(db)
    .await?)
}

/// Add `user_id` to the project or change their role.
pub async fn set_member(
    db: &Db,
    project_id: i64,
    user_id: i64,
    role: Role,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO project_members (project_id, user_id, role) VALUES (?, ?, ?)
         ON CONFLICT (project_id, user_id) DO UPDATE SET role = excluded.role",
    )
    .bind(project_id)
    .bind(user_id)
    .bind(role)
    .execute(db)
    .await?;
    Ok(())
}

pub async fn remove_member(db: &Db, project_id: i64, user_id: i64) -> Result<(), StoreError> {
    let done = sqlx::query("DELETE FROM project_members WHERE project_id = ? AND user_id = ?")
        .bind(project_id)
        .bind(user_id)
        .execute(db)
        .await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound("member"));
    }
    Ok(())
}

pub async fn members(db: &Db, project_id: i64) -> Result<Vec<Member>, StoreError> {
    Ok(sqlx::query_as::<_, Member>(
        "SELECT m.user_id, u.username, m.role, m.added_at
         FROM project_members m JOIN users u ON u.id = m.user_id
         WHERE m.project_id = ? ORDER BY u.username",
    )
    .bind(project_id)
    .fetch_all(db)
    .await?)
}
