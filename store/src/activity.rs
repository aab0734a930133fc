//! The activity log: who did what to which record, per project.

use serde::Serialize;
use sqlx::{FromRow, SqliteConnection};

use crate::page::{Page, PageRequest};
use crate::{Db, StoreError};

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct Activity {
    pub id: i64,
    pub project_id: Option<i64>,
    pub user_id: Option<i64>,
    pub username: Option<String>,
    /// `<subject>.<verb>`, e.g. `object.created`, `review.created`.
    pub action: String,
    pub subject_type: String,
    pub subject_id: Option<i64>,
    #[schema(value_type = Object)]
    #[sqlx(json)]
    pub detail: serde_json::Value,
    pub created_at: String,
}

/// Append an entry inside the caller's transaction, so the log never disagrees with
/// the change it describes.
pub async fn record(
    conn: &mut SqliteConnection,
    project_id: Option<i64>,
    user_id: Option<i64>,
    action: &str,
    subject_type: &str,
    subject_id: Option<i64>,
    detail: serde_json::Value,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO activity (project_id, user_id, action, subject_type, subject_id, detail)
         VALUES (?, ?, ?, ?, ?, ?)",
    )
    .bind(project_id)
    .bind(user_id)
    .bind(action)
    .bind(subject_type)
    .bind(subject_id)
    .bind(detail.to_string())
    .execute(conn)
    .await?;
    Ok(())
}

/// A project's activity, newest first.
pub async fn list(
    db: &Db,
    project_id: i64,
    page: &PageRequest,
) -> Result<Page<Activity>, StoreError> {
    let rows = sqlx::query_as::<_, Activity>(
        "SELECT a.id, a.project_id, a.user_id, u.username, a.action, a.subject_type,
                a.subject_id, a.detail, a.created_at
         FROM activity a LEFT JOIN users u ON u.id = a.user_id
         WHERE a.project_id = ? AND a.id < ? ORDER BY a.id DESC LIMIT ?",
    )
    .bind(project_id)
    .bind(page.before_id())
    .bind(page.fetch())
    .fetch_all(db)
    .await?;
    Ok(Page::from_rows(rows, page, |a| a.id))
}
