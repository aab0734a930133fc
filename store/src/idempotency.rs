//! Idempotency keys: the first response to a POST is kept so a retry with the same key
//! gets it back instead of doing the work twice.

use crate::{Db, StoreError};

/// What to do with a request that carries an `Idempotency-Key`.
#[derive(Debug)]
pub enum Claim {
    /// First time (or the first request's lease expired): run it, renew the lease with
    /// [`renew`] while it runs, then [`complete`] (or [`release`] if it failed on our
    /// side).
    Fresh(Lease),
    /// Seen before with the same request: send this response again.
    Replay {
        status: u16,
        content_type: Option<String>,
        body: Vec<u8>,
    },
    /// Seen before with a different method, path or body.
    Mismatch,
    /// The first request with this key is still running; its lease ends in about this
    /// many seconds (a retry after that runs if its process died).
    InFlight { retry_after_secs: u64 },
}

/// The claim on a key a running request holds.
#[derive(Debug, Clone)]
pub struct Lease {
    pub user_id: i64,
    pub key: String,
    /// Random per claim: only the holder renews, completes or releases it.
    pub owner: String,
    /// How long the lease lasts after each renewal.
    pub duration: std::time::Duration,
}

fn expiry(duration: std::time::Duration) -> String {
    let d = chrono::Duration::from_std(duration).unwrap_or(chrono::Duration::MAX);
    (chrono::Utc::now() + d)
        .format("%Y-%m-%dT%H:%M:%S%.3fZ")
        .to_string()
}

/// Claim `key` for this request, atomically. A key whose first request is still marked
/// running but whose lease has expired (its process died) is taken over by a request
/// with the same method, path and body.
pub async fn claim(
    db: &Db,
    user_id: i64,
    key: &str,
    method: &str,
    path: &str,
    body_sha256: &str,
    lease: std::time::Duration,
) -> Result<Claim, StoreError> {
    let owner = uuid::Uuid::new_v4().to_string();
    let now = crate::now();
    let taken = sqlx::query(
        "INSERT INTO idempotency_keys (user_id, key, method, path, body_sha256, lease_owner,
            lease_expires_at)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)
         ON CONFLICT (user_id, key) DO UPDATE
            SET lease_owner = excluded.lease_owner, lease_expires_at = excluded.lease_expires_at
            WHERE idempotency_keys.status IS NULL
              AND (idempotency_keys.lease_expires_at IS NULL
                   OR idempotency_keys.lease_expires_at < ?8)
              AND idempotency_keys.method = excluded.method
              AND idempotency_keys.path = excluded.path
              AND idempotency_keys.body_sha256 = excluded.body_sha256",
    )
    .bind(user_id)
    .bind(key)
    .bind(method)
    .bind(path)
    .bind(body_sha256)
    .bind(&owner)
    .bind(expiry(lease))
    .bind(&now)
    .execute(db)
    .await?;
    if taken.rows_affected() == 1 {
        return Ok(Claim::Fresh(Lease {
            user_id,
            key: key.to_string(),
            owner,
            duration: lease,
        }));
    }
    type Row = (
        String,
        String,
        String,
        Option<i64>,
        Option<String>,
        Option<Vec<u8>>,
        Option<String>,
    );
    let row: Option<Row> = sqlx::query_as(
        "SELECT method, path, body_sha256, status, content_type, body, lease_expires_at
         FROM idempotency_keys WHERE user_id = ? AND key = ?",
    )
    .bind(user_id)
    .bind(key)
    .fetch_optional(db)
    .await?;
    // Released between our insert and select: treat as a fresh claim by retrying once.
    let Some((m, p, sha, status, content_type, body, lease_expires_at)) = row else {
        return Box::pin(claim(db, user_id, key, method, path, body_sha256, lease)).await;
    };
    if m != method || p != path || sha != body_sha256 {
        return Ok(Claim::Mismatch);
    }
    match status {
        None => {
            let left = lease_expires_at
                .and_then(|t| chrono::DateTime::parse_from_rfc3339(&t).ok())
                .map(|t| (t.with_timezone(&chrono::Utc) - chrono::Utc::now()).num_seconds())
                .unwrap_or(0);
            Ok(Claim::InFlight {
                retry_after_secs: u64::try_from(left).unwrap_or(0).max(1),
            })
        }
        Some(status) => Ok(Claim::Replay {
            status: u16::try_from(status).unwrap_or(500),
            content_type,
            body: body.unwrap_or_default(),
        }),
    }
}

/// Extend a running request's lease; false when it is no longer held (it expired and
/// another request took the key over, or the key was completed).
pub async fn renew(db: &Db, lease: &Lease) -> Result<bool, StoreError> {
    let done = sqlx::query(
        "UPDATE idempotency_keys SET lease_expires_at = ?
         WHERE user_id = ? AND key = ? AND lease_owner = ? AND status IS NULL",
    )
    .bind(expiry(lease.duration))
    .bind(lease.user_id)
    .bind(&lease.key)
    .bind(&lease.owner)
    .execute(db)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Keep the response of a fresh claim (only while the claim is still this request's).
pub async fn complete(
    db: &Db,
    lease: &Lease,
    status: u16,
    content_type: Option<&str>,
    body: &[u8],
) -> Result<(), StoreError> {
    sqlx::query(
        "UPDATE idempotency_keys SET status = ?, content_type = ?, body = ?,
            lease_owner = NULL, lease_expires_at = NULL
         WHERE user_id = ? AND key = ? AND lease_owner = ?",
    )
    .bind(i64::from(status))
    .bind(content_type)
    .bind(body)
    .bind(lease.user_id)
    .bind(&lease.key)
    .bind(&lease.owner)
    .execute(db)
    .await?;
    Ok(())
}

/// Forget a claim (the request failed on the server's side, so a retry should run).
pub async fn release(db: &Db, lease: &Lease) -> Result<(), StoreError> {
    sqlx::query(
        "DELETE FROM idempotency_keys
         WHERE user_id = ? AND key = ? AND lease_owner = ? AND status IS NULL",
    )
    .bind(lease.user_id)
    .bind(&lease.key)
    .bind(&lease.owner)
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[tokio::test]
    async fn an_expired_lease_is_taken_over_and_a_live_one_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let db = crate::connect(&format!("sqlite://{}", dir.path().join("t.db").display()))
            .await
            .unwrap();
        let user = crate::users::create_user(&db, "u", None, false)
            .await
            .unwrap();
        let short = Duration::from_millis(300);
        let Claim::Fresh(first) = claim(&db, user.id, "k", "POST", "/x", "h", short)
            .await
            .unwrap()
        else {
            panic!("first claim is fresh");
        };
        // Live and renewed: a retry waits.
        assert!(renew(&db, &first).await.unwrap());
        assert!(matches!(
            claim(&db, user.id, "k", "POST", "/x", "h", short)
                .await
                .unwrap(),
            Claim::InFlight { .. }
        ));
        // A different request with the key is a mismatch, expired or not.
        tokio::time::sleep(Duration::from_millis(400)).await;
        assert!(matches!(
            claim(&db, user.id, "k", "POST", "/y", "h", short)
                .await
                .unwrap(),
            Claim::Mismatch
        ));
        // The holder stopped renewing (it died): the same request takes the key over.
        let Claim::Fresh(second) = claim(&db, user.id, "k", "POST", "/x", "h", short)
            .await
            .unwrap()
        else {
            panic!("an expired lease is taken over");
        };
        // The old holder can no longer renew, complete or release it.
        assert!(!renew(&db, &first).await.unwrap());
        complete(&db, &first, 201, None, b"old").await.unwrap();
        release(&db, &first).await.unwrap();
        complete(&db, &second, 201, Some("application/json"), b"new")
            .await
            .unwrap();
        match claim(&db, user.id, "k", "POST", "/x", "h", short)
            .await
            .unwrap()
        {
            Claim::Replay { status, body, .. } => {
                assert_eq!(status, 201);
                assert_eq!(body, b"new");
            }
            other => panic!("expected a replay, got {other:?}"),
        }
    }
}
