//! Accounts, API tokens (stored as sha256 of the secret) and browser sessions.

use serde::Serialize;
use sha2::{Digest, Sha256};
use sqlx::FromRow;

use crate::{Db, StoreError};

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct User {
    pub id: i64,
    pub username: String,
    pub is_admin: bool,
    pub created_at: String,
}

/// A user with the password hash, for logging in; never serialised.
#[derive(Debug, Clone, FromRow)]
pub struct Credentials {
    pub id: i64,
    pub password_hash: Option<String>,
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct ApiToken {
    pub id: i64,
    pub user_id: i64,
    pub name: String,
    pub created_at: String,
    pub last_used_at: Option<String>,
    pub revoked_at: Option<String>,
}

#[derive(Debug, Clone, FromRow)]
pub struct Session {
    pub user_id: i64,
    pub csrf_token: String,
    pub expires_at: String,
}

/// sha256 hex of a secret (token or session cookie): what the database keeps.
pub fn hash_secret(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

/// Check a username: 1-64 characters of letters, digits, `.`, `_`, `-`.
pub fn validate_username(name: &str) -> Result<(), StoreError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(StoreError::Invalid(format!(
            "username {name:?} must be 1-64 letters, digits, '.', '_' or '-'"
        )))
    }
}

pub async fn create_user(
    db: &Db,
    username: &str,
    password_hash: Option<&str>,
    is_admin: bool,
) -> Result<User, StoreError> {
    validate_username(username)?;
    let user = sqlx::query_as::<_, User>(
        "INSERT INTO users (username, password_hash, is_admin) VALUES (?, ?, ?)
         RETURNING id, username, is_admin, created_at",
    )
    .bind(username)
    .bind(password_hash)
    .bind(is_admin)
    .fetch_one(db)
    .await
    .map_err(StoreError::from)
    .map_err(|e| {
        if e.is_unique_violation() {
            StoreError::Conflict(format!("user {username:?} already exists"))
        } else {
            e
        }
    })?;
    Ok(user)
}

pub async fn count_users(db: &Db) -> Result<i64, StoreError> {
    Ok(sqlx::query_scalar("SELECT COUNT(*) FROM users")
        .fetch_one(db)
        .await?)
}

pub async fn get_user(db: &Db, id: i64) -> Result<User, StoreError> {
    sqlx::query_as::<_, User>("SELECT id, username, is_admin, created_at FROM users WHERE id = ?")
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("user"))
}

pub async fn find_user(db: &Db, username: &str) -> Result<Option<User>, StoreError> {
    Ok(sqlx::query_as::<_, User>(
        "SELECT id, username, is_admin, created_at FROM users WHERE username = ?",
    )
    .bind(username)
    .fetch_optional(db)
    .await?)
}

pub async fn credentials(db: &Db, username: &str) -> Result<Option<Credentials>, StoreError> {
    Ok(
        sqlx::query_as::<_, Credentials>("SELECT id, password_hash FROM users WHERE username = ?")
            .bind(username)
            .fetch_optional(db)
            .await?,
    )
}

pub async fn set_password(db: &Db, user_id: i64, password_hash: &str) -> Result<(), StoreError> {
    sqlx::query("UPDATE users SET password_hash = ? WHERE id = ?")
        .bind(password_hash)
        .bind(user_id)
        .execute(db)
        .await?;
    Ok(())
}

/// Store a token for `user_id` whose secret is `secret` (the caller generated it).
pub async fn create_token(
    db: &Db,
    user_id: i64,
    name: &str,
    secret: &str,
) -> Result<ApiToken, StoreError> {
    crate::text::check("the token's name", crate::TextKind::Name, name)?;
    let token = sqlx::query_as::<_, ApiToken>(
        "INSERT INTO api_tokens (user_id, name, token_hash) VALUES (?, ?, ?)
         RETURNING id, user_id, name, created_at, last_used_at, revoked_at",
    )
    .bind(user_id)
    .bind(name)
    .bind(hash_secret(secret))
    .fetch_one(db)
    .await?;
    Ok(token)
}

/// What the database knows of a token secret, revoked ones included.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TokenStatus {
    /// No token has this secret.
    Unknown,
    /// A live token of `user_id`.
    Active { user_id: i64 },
    /// A token of `user_id` revoked at `revoked_at`.
    Revoked { user_id: i64, revoked_at: String },
}

pub async fn token_status(db: &Db, secret: &str) -> Result<TokenStatus, StoreError> {
    let row: Option<(i64, Option<String>)> =
        sqlx::query_as("SELECT user_id, revoked_at FROM api_tokens WHERE token_hash = ?")
            .bind(hash_secret(secret))
            .fetch_optional(db)
            .await?;
    Ok(match row {
        None => TokenStatus::Unknown,
        Some((user_id, None)) => TokenStatus::Active { user_id },
        Some((user_id, Some(revoked_at))) => TokenStatus::Revoked {
            user_id,
            revoked_at,
        },
    })
}

/// Register a token whose secret was chosen outside (the bootstrap admin token) unless
/// a token with that secret exists, live or revoked: a revoked one stays revoked.
/// True when it was stored now.
pub async fn register_token_once(
    db: &Db,
    user_id: i64,
    name: &str,
    secret: &str,
) -> Result<bool, StoreError> {
    crate::text::check("the token's name", crate::TextKind::Name, name)?;
    let done = sqlx::query(
        "INSERT INTO api_tokens (user_id, name, token_hash) VALUES (?, ?, ?)
         ON CONFLICT (token_hash) DO NOTHING",
    )
    .bind(user_id)
    .bind(name)
    .bind(hash_secret(secret))
    .execute(db)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// How often a token's `last_used_at` is written at most (a read on every request, a
/// write only when the stored time is older than this).
pub const LAST_USED_RESOLUTION_SECS: i64 = 60;

/// The user a bearer token belongs to, if it exists and is not revoked. Records the use
/// in the token's `last_used_at`, at most once per [`LAST_USED_RESOLUTION_SECS`].
pub async fn user_for_token(db: &Db, secret: &str) -> Result<Option<User>, StoreError> {
    #[derive(FromRow)]
    struct Row {
        #[sqlx(flatten)]
        user: User,
        token_id: i64,
        last_used_at: Option<String>,
    }
    let row = sqlx::query_as::<_, Row>(
        "SELECT u.id, u.username, u.is_admin, u.created_at, t.id AS token_id, t.last_used_at
         FROM api_tokens t JOIN users u ON u.id = t.user_id
         WHERE t.token_hash = ? AND t.revoked_at IS NULL",
    )
    .bind(hash_secret(secret))
    .fetch_optional(db)
    .await?;
    let Some(row) = row else { return Ok(None) };
    let stale_before = (chrono::Utc::now() - chrono::Duration::seconds(LAST_USED_RESOLUTION_SECS))
        .format("%Y-%m-%dT%H:%M:%S%.3fZ")
        .to_string();
    if row
        .last_used_at
        .as_deref()
        .is_none_or(|t| t < stale_before.as_str())
    {
        sqlx::query(
            "UPDATE api_tokens SET last_used_at = ?
             WHERE id = ? AND (last_used_at IS NULL OR last_used_at < ?)",
        )
        .bind(crate::now())
        .bind(row.token_id)
        .bind(&stale_before)
        .execute(db)
        .await?;
    }
    Ok(Some(row.user))
}

pub async fn list_tokens(db: &Db, user_id: i64) -> Result<Vec<ApiToken>, StoreError> {
    Ok(sqlx::query_as::<_, ApiToken>(
        "SELECT id, user_id, name, created_at, last_used_at, revoked_at
         FROM api_tokens WHERE user_id = ? ORDER BY id",
    )
    .bind(user_id)
    .fetch_all(db)
    .await?)
}

pub async fn revoke_token(db: &Db, user_id: i64, token_id: i64) -> Result<(), StoreError> {
    let done = sqlx::query(
        "UPDATE api_tokens SET revoked_at = ? WHERE id = ? AND user_id = ? AND revoked_at IS NULL",
    )
    .bind(crate::now())
    .bind(token_id)
    .bind(user_id)
    .execute(db)
    .await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound("token"));
    }
    Ok(())
}

/// Store a session whose cookie value is `secret`, valid until `expires_at` (RFC 3339).
pub async fn create_session(
    db: &Db,
    user_id: i64,
    secret: &str,
    csrf_token: &str,
    expires_at: &str,
) -> Result<(), StoreError> {
    sqlx::query("INSERT INTO sessions (id, user_id, csrf_token, expires_at) VALUES (?, ?, ?, ?)")
        .bind(hash_secret(secret))
        .bind(user_id)
        .bind(csrf_token)
        .bind(expires_at)
        .execute(db)
        .await?;
    Ok(())
}

/// The session for a cookie value, if it has not expired.
pub async fn find_session(db: &Db, secret: &str) -> Result<Option<Session>, StoreError> {
    Ok(sqlx::query_as::<_, Session>(
        "SELECT user_id, csrf_token, expires_at FROM sessions WHERE id = ? AND expires_at > ?",
    )
    .bind(hash_secret(secret))
    .bind(crate::now())
    .fetch_optional(db)
    .await?)
}

pub async fn delete_session(db: &Db, secret: &str) -> Result<(), StoreError> {
    sqlx::query("DELETE FROM sessions WHERE id = ?")
        .bind(hash_secret(secret))
        .execute(db)
        .await?;
    Ok(())
}
