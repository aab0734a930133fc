//! Idempotency keys: the first response to a POST is kept so a retry with the same key
//! gets it back instead of doing the work twice.

use crate::{Db, StoreError};

/// What to do with a request that carries an `Idempotency-Key`.
#[derive(Debug)]
pub enum Claim {
    /// First time: run it, then [`complete`] (or [`release`] if it failed on our side).
    Fresh,
    /// Seen before with the same request: send this response again.
    Replay {
        status: u16,
        content_type: Option<String>,
        body: Vec<u8>,
    },
    /// Seen before with a different method, path or body.
    Mismatch,
    /// The first request with this key is still running.
    InFlight,
}

/// Claim `key` for this request, atomically.
pub async fn claim(
    db: &Db,
    user_id: i64,
    key: &str,
    method: &str,
    path: &str,
    body_sha256: &str,
) -> Result<Claim, StoreError> {
    let inserted = sqlx::query(
        "INSERT INTO idempotency_keys (user_id, key, method, path, body_sha256)
         VALUES (?, ?, ?, ?, ?) ON CONFLICT (user_id, key) DO NOTHING",
    )
    .bind(user_id)
    .bind(key)
    .bind(method)
    .bind(path)
    .bind(body_sha256)
    .execute(db)
    .await?;
    if inserted.rows_affected() == 1 {
        return Ok(Claim::Fresh);
    }
    type Row = (
        String,
        String,
        String,
        Option<i64>,
        Option<String>,
        Option<Vec<u8>>,
    );
    let row: Option<Row> = sqlx::query_as(
        "SELECT method, path, body_sha256, status, content_type, body
         FROM idempotency_keys WHERE user_id = ? AND key = ?",
    )
    .bind(user_id)
    .bind(key)
    .fetch_optional(db)
    .await?;
    // Released between our insert and select: treat as a fresh claim by retrying once.
    let Some((m, p, sha, status, content_type, body)) = row else {
        return Box::pin(claim(db, user_id, key, method, path, body_sha256)).await;
    };
    if m != method || p != path || sha != body_sha256 {
        return Ok(Claim::Mismatch);
    }
    match status {
        None => Ok(Claim::InFlight),
        Some(status) => Ok(Claim::Replay {
            status: u16::try_from(status).unwrap_or(500),
            content_type,
            body: body.unwrap_or_default(),
        }),
    }
}

/// Keep the response of a fresh claim.
pub async fn complete(
    db: &Db,
    user_id: i64,
    key: &str,
    status: u16,
    content_type: Option<&str>,
    body: &[u8],
) -> Result<(), StoreError> {
    sqlx::query(
        "UPDATE idempotency_keys SET status = ?, content_type = ?, body = ?
         WHERE user_id = ? AND key = ?",
    )
    .bind(i64::from(status))
    .bind(content_type)
    .bind(body)
    .bind(user_id)
    .bind(key)
    .execute(db)
    .await?;
    Ok(())
}

/// Forget a claim (the request failed on the server's side, so a retry should run).
pub async fn release(db: &Db, user_id: i64, key: &str) -> Result<(), StoreError> {
    sqlx::query("DELETE FROM idempotency_keys WHERE user_id = ? AND key = ?")
        .bind(user_id)
        .bind(key)
        .execute(db)
        .await?;
    Ok(())
}

/// Drop keys older than `days` days.
pub async fn expire(db: &Db, days: i64) -> Result<u64, StoreError> {
    let done = sqlx::query(
        "DELETE FROM idempotency_keys WHERE created_at < strftime('%Y-%m-%dT%H:%M:%fZ', 'now', ?)",
    )
    .bind(format!("-{days} days"))
    .execute(db)
    .await?;
    Ok(done.rows_affected())
}
