//! `Idempotency-Key` on POST: the first response is stored and replayed for a retry with
//! the same key and the same request; the same key with another request is 422. While
//! the first request runs, its key holds a lease this process renews; a retry during
//! it is 409 with `Retry-After`, a retry after a crash (the lease ran out) runs.

use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use capgrasp_store::idempotency::{self, Claim, Lease};
use sha2::{Digest, Sha256};

use crate::app::AppState;
use crate::auth;
use crate::error::ApiError;

pub const HEADER: &str = "idempotency-key";
/// Set on a replayed response.
pub const REPLAYED_HEADER: &str = "idempotent-replayed";
/// Responses larger than this are not kept (POST responses are small JSON documents).
const MAX_STORED_RESPONSE: usize = 16 * 1024 * 1024;

pub async fn layer(State(state): State<AppState>, req: Request, next: Next) -> Response {
    if req.method() != Method::POST {
        return next.run(req).await;
    }
    let Some(key) = req.headers().get(HEADER) else {
        return next.run(req).await;
    };
    let key = match key.to_str() {
        Ok(k) if !k.is_empty() && k.len() <= 255 => k.to_string(),
        _ => {
            return ApiError::bad_request("Idempotency-Key must be 1-255 visible ASCII characters")
                .into_response();
        }
    };
    let principal = match auth::resolve(&state, req.headers()).await {
        Ok(Some(p)) => p,
        // Unauthenticated: the handler answers 401; nothing to remember.
        Ok(None) => return next.run(req).await,
        Err(e) => return e.into_response(),
    };
    let (mut parts, body) = req.into_parts();
    let limit = usize::try_from(state.config.max_upload_bytes)
        .unwrap_or(usize::MAX)
        .saturating_add(1024 * 1024);
    let bytes = match axum::body::to_bytes(body, limit).await {
        Ok(b) => b,
        Err(_) => return ApiError::too_large(state.config.max_upload_bytes).into_response(),
    };
    let boundary = parts
        .headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|ct| {
            ct.split(';')
                .find_map(|p| p.trim().strip_prefix("boundary="))
        })
        .map(|b| b.trim_matches('"').to_string());
    let fingerprint = body_fingerprint(&bytes, boundary.as_deref());
    let path = parts.uri.path_and_query().map_or_else(
        || parts.uri.path().to_string(),
        |pq| pq.as_str().to_string(),
    );
    let user_id = principal.user.id;
    let lease = state.config.idempotency_lease;
    let claim =
        idempotency::claim(&state.db, user_id, &key, "POST", &path, &fingerprint, lease).await;
    match claim {
        Err(e) => ApiError::from(e).into_response(),
        Ok(Claim::Mismatch) => ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "idempotency-key-reused",
            "Idempotency-Key reused",
            "this Idempotency-Key was used before for a different request; use a new key",
        )
        .into_response(),
        Ok(Claim::InFlight { retry_after_secs }) => {
            let mut res = ApiError::conflict(
                "the first request with this Idempotency-Key is still running; retry later",
            )
            .into_response();
            res.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(retry_after_secs));
            res
        }
        Ok(Claim::Replay {
            status,
            content_type,
            body,
        }) => {
            let mut res = Response::new(Body::from(body));
            *res.status_mut() = StatusCode::from_u16(status).unwrap_or(StatusCode::OK);
            if let Some(ct) = content_type.and_then(|c| HeaderValue::from_str(&c).ok()) {
                res.headers_mut().insert(header::CONTENT_TYPE, ct);
            }
            res.headers_mut()
                .insert(REPLAYED_HEADER, HeaderValue::from_static("true"));
            res
        }
        Ok(Claim::Fresh(lease)) => {
            parts.extensions.insert(principal);
            // The lease is renewed while the handler runs, so a retry waits; if this
            // process dies, renewals stop and a retry after the lease runs again.
            let renewer = tokio::spawn(renew_while_running(state.db.clone(), lease.clone()));
            let res = next
                .run(Request::from_parts(parts, Body::from(bytes)))
                .await;
            let res = remember(&state, &lease, res).await;
            renewer.abort();
            res
        }
    }
}

async fn renew_while_running(db: capgrasp_store::Db, lease: Lease) {
    let every = (lease.duration / 3).max(std::time::Duration::from_millis(50));
    loop {
        tokio::time::sleep(every).await;
        match idempotency::renew(&db, &lease).await {
            Ok(true) => {}
            Ok(false) => return,
            Err(e) => tracing::warn!(error = %e, "could not renew an idempotency key's lease"),
        }
    }
}

/// Store the response of a fresh request (or forget the key after a server error, so a
/// retry runs again) and hand the response on.
async fn remember(state: &AppState, lease: &Lease, res: Response) -> Response {
    let status = res.status();
    if status.is_server_error() {
        if let Err(e) = idempotency::release(&state.db, lease).await {
            tracing::warn!(error = %e, "could not release an idempotency key");
        }
        return res;
    }
    let (parts, body) = res.into_parts();
    let bytes: Bytes = match axum::body::to_bytes(body, MAX_STORED_RESPONSE).await {
        Ok(b) => b,
        Err(e) => {
            let _ = idempotency::release(&state.db, lease).await;
            return ApiError::internal(format!("response body: {e}")).into_response();
        }
    };
    let content_type = parts
        .headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok());
    if let Err(e) =
        idempotency::complete(&state.db, lease, status.as_u16(), content_type, &bytes).await
    {
        tracing::warn!(error = %e, "could not store an idempotent response");
    }
    Response::from_parts(parts, Body::from(bytes))
}

/// sha256 of the body, with a multipart boundary blanked out: a client that retries
/// the same form gets a new random boundary but sends the same request.
fn body_fingerprint(body: &[u8], boundary: Option<&str>) -> String {
    let mut hasher = Sha256::new();
    match boundary.map(str::as_bytes).filter(|b| !b.is_empty()) {
        Some(b) => {
            let mut rest = body;
            while let Some(at) = find(rest, b) {
                hasher.update(&rest[..at]);
                hasher.update(b"\0boundary\0");
                rest = &rest[at + b.len()..];
            }
            hasher.update(rest);
        }
        None => hasher.update(body),
    }
    hex::encode(hasher.finalize())
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingerprint_ignores_the_multipart_boundary_only() {
        let a = body_fingerprint(b"--AAA\r\nx\r\n--AAA--", Some("AAA"));
        let b = body_fingerprint(b"--BBBB\r\nx\r\n--BBBB--", Some("BBBB"));
        let c = body_fingerprint(b"--BBBB\r\ny\r\n--BBBB--", Some("BBBB"));
        assert_eq!(a, b);
        assert_ne!(b, c);
        assert_ne!(
            body_fingerprint(b"{}", None),
            body_fingerprint(b"{ }", None)
        );
    }
}
