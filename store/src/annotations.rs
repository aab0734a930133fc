//! Annotations: a user's label (good / bad / unsure) and comment on one grasp.

use serde::{Deserialize, Serialize};
use sqlx::FromRow;

use crate::page::{Page, PageRequest};
use crate::text::{self, TextKind};
use crate::{Db, Scope, StoreError};

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, sqlx::Type, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
#[sqlx(rename_all = "lowercase")]
pub enum Label {
    Good,
    Bad,
    Unsure,
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct Annotation {
    pub id: i64,
    pub grasp_id: i64,
    pub grasp_set_id: i64,
    pub project_id: i64,
    pub label: Label,
    pub comment: String,
    pub author_id: Option<i64>,
    pub author: Option<String>,
    pub created_at: String,
    pub updated_at: String,
}

const SELECT: &str = "SELECT a.id, a.grasp_id, g.grasp_set_id, s.project_id, a.label, a.comment,
        a.author_id, u.username AS author, a.created_at, a.updated_at
    FROM annotations a
    JOIN grasps g ON g.id = a.grasp_id
    JOIN grasp_sets s ON s.id = g.grasp_set_id
    LEFT JOIN users u ON u.id = a.author_id";

#[derive(Debug, Clone, Default)]
pub struct AnnotationFilter {
    pub project_id: Option<i64>,
    pub grasp_set_id: Option<i64>,
    pub grasp_id: Option<i64>,
    pub author_id: Option<i64>,
}

pub async fn create(
    db: &Db,
    grasp_id: i64,
    label: Label,
    comment: &str,
    author_id: i64,
) -> Result<Annotation, StoreError> {
    text::check("the comment", TextKind::Comment, comment)?;
    let mut tx = crate::begin_immediate(db).await?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO annotations (grasp_id, label, comment, author_id) VALUES (?, ?, ?, ?)
         RETURNING id",
    )
    .bind(grasp_id)
    .bind(label)
    .bind(comment)
    .bind(author_id)
    .fetch_one(&mut *tx)
    .await?;
    let sql = format!("{SELECT} WHERE a.id = ?");
    let a = sqlx::query_as::<_, Annotation>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_one(&mut *tx)
        .await?;
    crate::activity::record(
        &mut tx,
        Some(a.project_id),
        Some(author_id),
        "annotation.created",
        "annotation",
        Some(id),
        serde_json::json!({"grasp_id": grasp_id, "label": label}),
    )
    .await?;
    tx.commit().await?;
    Ok(a)
}

pub async fn get(db: &Db, id: i64) -> Result<Annotation, StoreError> {
    let sql = format!("{SELECT} WHERE a.id = ?");
    sqlx::query_as::<_, Annotation>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("annotation"))
}

pub async fn list(
    db: &Db,
    scope: Scope,
    filter: &AnnotationFilter,
    page: &PageRequest,
) -> Result<Page<Annotation>, StoreError> {
    let sql = format!(
        "{SELECT}
         WHERE a.id < ?1
           AND (?2 IS NULL OR s.project_id = ?2)
           AND (?3 IS NULL OR s.project_id IN (SELECT project_id FROM project_members WHERE user_id = ?3))
           AND (?4 IS NULL OR g.grasp_set_id = ?4)
           AND (?5 IS NULL OR a.grasp_id = ?5)
           AND (?6 IS NULL OR a.author_id = ?6)
         ORDER BY a.id DESC LIMIT ?7"
    );
    let rows = sqlx::query_as::<_, Annotation>(sqlx::AssertSqlSafe(sql))
        .bind(page.before_id())
        .bind(filter.project_id)
        .bind(scope.member_filter())
        .bind(filter.grasp_set_id)
        .bind(filter.grasp_id)
        .bind(filter.author_id)
        .bind(page.fetch())
        .fetch_all(db)
        .await?;
    Ok(Page::from_rows(rows, page, |a| a.id))
}

pub async fn update(
    db: &Db,
    id: i64,
    label: Option<Label>,
    comment: Option<&str>,
    user_id: i64,
) -> Result<Annotation, StoreError> {
    text::check_opt("the comment", TextKind::Comment, comment)?;
    let mut tx = crate::begin_immediate(db).await?;
    let done = sqlx::query(
        "UPDATE annotations SET label = COALESCE(?, label), comment = COALESCE(?, comment),
            updated_at = ? WHERE id = ?",
    )
    .bind(label)
    .bind(comment)
    .bind(crate::now())
    .bind(id)
    .execute(&mut *tx)
    .await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound("annotation"));
    }
    let sql = format!("{SELECT} WHERE a.id = ?");
    let a = sqlx::query_as::<_, Annotation>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_one(&mut *tx)
        .await?;
    crate::activity::record(
        &mut tx,
        Some(a.project_id),
        Some(user_id),
        "annotation.updated",
        "annotation",
        Some(id),
        serde_json::json!({"label": a.label}),
    )
    .await?;
    tx.commit().await?;
    Ok(a)
}

pub async fn delete(db: &Db, id: i64, user_id: i64) -> Result<(), StoreError> {
    let a = get(db, id).await?;
    let mut tx = crate::begin_immediate(db).await?;
    sqlx::query("DELETE FROM annotations WHERE id = ?")
        .bind(id)
        .execute(&mut *tx)
        .await?;
    crate::activity::record(
        &mut tx,
        Some(a.project_id),
        Some(user_id),
        "annotation.deleted",
        "annotation",
        Some(id),
        serde_json::json!({}),
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// Every annotation on the grasps of one set, oldest first.
pub async fn of_grasp_set(db: &Db, grasp_set_id: i64) -> Result<Vec<Annotation>, StoreError> {
    let sql = format!("{SELECT} WHERE g.grasp_set_id = ? ORDER BY a.id");
    Ok(sqlx::query_as::<_, Annotation>(sqlx::AssertSqlSafe(sql))
        .bind(grasp_set_id)
        .fetch_all(db)
        .await?)
}
