//! Reviews: a reviewer moves a grasp set through unreviewed -> in_review ->
//! accepted / rejected (with a reason), agreeing or disagreeing with its annotations.

use serde::{Deserialize, Serialize};
use sqlx::FromRow;

use crate::grasp_sets::ReviewState;
use crate::page::{Page, PageRequest};
use crate::text::{self, TextKind};
use crate::{Db, Scope, StoreError};

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, sqlx::Type, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
#[sqlx(rename_all = "lowercase")]
pub enum Verdict {
    Agree,
    Disagree,
    #[default]
    Comment,
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct Review {
    pub id: i64,
    pub grasp_set_id: i64,
    pub project_id: i64,
    pub reviewer_id: Option<i64>,
    pub reviewer: Option<String>,
    pub state: ReviewState,
    pub verdict: Verdict,
    pub comment: String,
    pub created_at: String,
    pub updated_at: String,
}

const SELECT: &str = "SELECT r.id, r.grasp_set_id, s.project_id, r.reviewer_id,
        u.username AS reviewer, r.state, r.verdict, r.comment, r.created_at, r.updated_at
    FROM reviews r
    JOIN grasp_sets s ON s.id = r.grasp_set_id
    LEFT JOIN users u ON u.id = r.reviewer_id";

fn check_reason(state: ReviewState, comment: &str) -> Result<(), StoreError> {
    if state == ReviewState::Rejected && comment.trim().is_empty() {
        return Err(StoreError::Invalid(
            "rejecting a grasp set needs a reason in `comment`".into(),
        ));
    }
    Ok(())
}

/// Record a review and move its grasp set to `state`, in one transaction.
pub async fn create(
    db: &Db,
    grasp_set_id: i64,
    state: ReviewState,
    verdict: Verdict,
    comment: &str,
    reviewer_id: i64,
) -> Result<Review, StoreError> {
    text::check("the comment", TextKind::Comment, comment)?;
    check_reason(state, comment)?;
    let mut tx = crate::begin_immediate(db).await?;
    let project_id: i64 = sqlx::query_scalar(
        "UPDATE grasp_sets SET review_state = ?, review_reason = ?, updated_at = ? WHERE id = ?
         RETURNING project_id",
    )
    .bind(state)
    .bind((state == ReviewState::Rejected).then_some(comment))
    .bind(crate::now())
    .bind(grasp_set_id)
    .fetch_optional(&mut *tx)
    .await?
    .ok_or(StoreError::NotFound("grasp set"))?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO reviews (grasp_set_id, reviewer_id, state, verdict, comment)
         VALUES (?, ?, ?, ?, ?) RETURNING id",
    )
    .bind(grasp_set_id)
    .bind(reviewer_id)
    .bind(state)
    .bind(verdict)
    .bind(comment)
    .fetch_one(&mut *tx)
    .await?;
    crate::activity::record(
        &mut tx,
        Some(project_id),
        Some(reviewer_id),
        "review.created",
        "grasp_set",
        Some(grasp_set_id),
        serde_json::json!({"review_id": id, "state": state, "verdict": verdict}),
    )
    .await?;
    let sql = format!("{SELECT} WHERE r.id = ?");
    let review = sqlx::query_as::<_, Review>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_one(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(review)
}

pub async fn get(db: &Db, id: i64) -> Result<Review, StoreError> {
    let sql = format!("{SELECT} WHERE r.id = ?");
    sqlx::query_as::<_, Review>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("review"))
}

pub async fn list(
    db: &Db,
    scope: Scope,
    project_id: Option<i64>,
    grasp_set_id: Option<i64>,
    page: &PageRequest,
) -> Result<Page<Review>, StoreError> {
    let sql = format!(
        "{SELECT}
         WHERE r.id < ?1
           AND (?2 IS NULL OR s.project_id = ?2)
           AND (?3 IS NULL OR s.project_id IN (SELECT project_id FROM project_members WHERE user_id = ?3))
           AND (?4 IS NULL OR r.grasp_set_id = ?4)
         ORDER BY r.id DESC LIMIT ?5"
    );
    let rows = sqlx::query_as::<_, Review>(sqlx::AssertSqlSafe(sql))
        .bind(page.before_id())
        .bind(project_id)
        .bind(scope.member_filter())
        .bind(grasp_set_id)
        .bind(page.fetch())
        .fetch_all(db)
        .await?;
    Ok(Page::from_rows(rows, page, |r| r.id))
}

/// Edit a review's verdict or comment (the state change it made stays in history).
pub async fn update(
    db: &Db,
    id: i64,
    verdict: Option<Verdict>,
    comment: Option<&str>,
) -> Result<Review, StoreError> {
    text::check_opt("the comment", TextKind::Comment, comment)?;
    let done = sqlx::query(
        "UPDATE reviews SET verdict = COALESCE(?, verdict), comment = COALESCE(?, comment),
            updated_at = ? WHERE id = ?",
    )
    .bind(verdict)
    .bind(comment)
    .bind(crate::now())
    .bind(id)
    .execute(db)
    .await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound("review"));
    }
    get(db, id).await
}
