//! Protections every request passes through, whatever its route: an early 413 on a
//! declared `Content-Length` over the limit, request body timeouts (a pause between
//! chunks and a total time), and the security headers of every response (`nosniff`
//! everywhere; a Content-Security-Policy and framing ban on HTML).
//!
//! The header read timeout (and keep-alive idle timeout) is the HTTP server's; see
//! [`crate::app::serve`].

use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::{Body, Bytes, HttpBody};
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tokio::time::{Instant, Sleep};

use crate::app::AppState;
use crate::error::ApiError;

/// The largest request body the server reads: the upload limit plus room for the
/// multipart framing and form fields around the file.
pub fn body_limit(max_upload_bytes: u64) -> u64 {
    max_upload_bytes.saturating_add(1024 * 1024)
}

/// Refuse a request whose declared `Content-Length` is over [`body_limit`] before any
/// of its body is read (the connection is closed, so the client stops sending).
pub async fn declared_length(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let limit = body_limit(state.config.max_upload_bytes);
    let declared = req
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit) {
        let mut res = ApiError::too_large(state.config.max_upload_bytes).into_response();
        res.headers_mut()
            .insert(header::CONNECTION, HeaderValue::from_static("close"));
        return res;
    }
    next.run(req).await
}

/// Give every request body an idle timeout (the longest pause between two chunks) and a
/// total timeout. A request whose body timed out is answered 408 and its connection
/// closed, whatever the handler made of the failed read.
pub async fn body_timeouts(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let (parts, body) = req.into_parts();
    let timed_out = Arc::new(AtomicBool::new(false));
    let body = Body::new(TimedBody::new(
        body,
        state.config.body_idle_timeout,
        state.config.body_timeout,
        timed_out.clone(),
    ));
    let res = next.run(Request::from_parts(parts, body)).await;
    if timed_out.load(Ordering::Relaxed) {
        let mut res = ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            "request-timeout",
            "The request body did not arrive in time",
            format!(
                "the body must arrive with no pause over {:?} and in {:?} in all",
                state.config.body_idle_timeout, state.config.body_timeout
            ),
        )
        .into_response();
        res.headers_mut()
            .insert(header::CONNECTION, HeaderValue::from_static("close"));
        return res;
    }
    res
}

/// A request body that fails once no chunk arrived for `idle`, or `total` passed.
struct TimedBody {
    inner: Body,
    idle: Duration,
    idle_sleep: Pin<Box<Sleep>>,
    deadline: Pin<Box<Sleep>>,
    timed_out: Arc<AtomicBool>,
}

impl TimedBody {
    fn new(inner: Body, idle: Duration, total: Duration, timed_out: Arc<AtomicBool>) -> Self {
        let now = Instant::now();
        Self {
            inner,
            idle,
            idle_sleep: Box::pin(tokio::time::sleep_until(now + idle)),
            deadline: Box::pin(tokio::time::sleep_until(now + total)),
            timed_out,
        }
    }
}

impl HttpBody for TimedBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, axum::Error>>> {
        let this = &mut *self;
        if let Poll::Ready(frame) = Pin::new(&mut this.inner).poll_frame(cx) {
            let next = Instant::now() + this.idle;
            this.idle_sleep.as_mut().reset(next);
            return Poll::Ready(frame);
        }
        if this.deadline.as_mut().poll(cx).is_ready()
            || this.idle_sleep.as_mut().poll(cx).is_ready()
        {
            this.timed_out.store(true, Ordering::Relaxed);
            return Poll::Ready(Some(Err(axum::Error::new("the request body timed out"))));
        }
        Poll::Pending
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// The policy of the dashboards: everything from this origin, no inline script or
/// style, no plugins, no framing, forms post only here.
pub const DASH_CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; \
    img-src 'self' data: blob:; object-src 'none'; base-uri 'none'; form-action 'self'; \
    frame-ancestors 'none'";
/// The policy of other HTML (the workbench, the fallback and API pages): the same, but
/// inline styles are allowed (the pages' own `<style>` blocks, the viewer's UI).
pub const DEFAULT_CSP: &str = "default-src 'self'; script-src 'self'; \
    style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; worker-src 'self' blob:; \
    object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// Security headers on every response: `X-Content-Type-Options: nosniff` and a
/// `Referrer-Policy` always; on HTML also a Content-Security-Policy (unless the handler
/// set its own) and `X-Frame-Options: DENY`.
pub async fn security_headers(req: Request, next: Next) -> Response {
    let dash = req.uri().path().starts_with("/dash");
    let mut res = next.run(req).await;
    let h = res.headers_mut();
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.entry(header::REFERRER_POLICY)
        .or_insert(HeaderValue::from_static("same-origin"));
    let html = h
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|ct| ct.trim_start().starts_with("text/html"));
    if html {
        h.entry(header::CONTENT_SECURITY_POLICY)
            .or_insert(HeaderValue::from_static(if dash {
                DASH_CSP
            } else {
                DEFAULT_CSP
            }));
        h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    }
    res
}
