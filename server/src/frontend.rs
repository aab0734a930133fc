//! The built workbench (`frontend/dist`) at `/`: gzip-compressed when the browser takes
//! it, Vite's content-hashed files under `/assets/` cached for a year, everything else
//! (the HTML, which names the current hashes) revalidated on every load. Unknown paths
//! get `index.html`, so the workbench's own links (`/#/objects/...`) and reloads work.

use std::path::Path;

use axum::Router;
use axum::extract::Request;
use axum::http::header::{CACHE_CONTROL, HeaderValue};
use axum::middleware::{self, Next};
use axum::response::Response;
use tower_http::compression::CompressionLayer;
use tower_http::services::{ServeDir, ServeFile};

use crate::app::AppState;

/// Where Vite writes its content-hashed output (`build.assetsDir`).
pub const HASHED_ASSETS: &str = "/assets/";
/// A hashed file's name changes with its content: browsers may keep it for a year.
pub const IMMUTABLE: &str = "public, max-age=31536000, immutable";
/// The HTML (and anything without a hash in its name) is never used unrevalidated.
pub const REVALIDATE: &str = "no-cache";

/// The Cache-Control a frontend path is served with.
pub fn cache_control_for(path: &str) -> &'static str {
    if path.starts_with(HASHED_ASSETS) {
        IMMUTABLE
    } else {
        REVALIDATE
    }
}

async fn cache_control(req: Request, next: Next) -> Response {
    let policy = cache_control_for(req.uri().path());
    let mut res = next.run(req).await;
    // A missing asset answered with index.html must not be cached as that asset.
    let is_html = res
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|t| t.starts_with("text/html"));
    let value = if is_html || !res.status().is_success() {
        REVALIDATE
    } else {
        policy
    };
    res.headers_mut()
        .insert(CACHE_CONTROL, HeaderValue::from_static(value));
    res
}

/// The router that serves `dir` (a `frontend/dist` with an `index.html`).
pub fn router(dir: &Path) -> Router<AppState> {
    Router::new()
        .fallback_service(ServeDir::new(dir).fallback(ServeFile::new(dir.join("index.html"))))
        .layer(middleware::from_fn(cache_control))
        .layer(CompressionLayer::new())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashed_assets_are_immutable_and_the_rest_revalidates() {
        assert_eq!(cache_control_for("/assets/index-3f2a9c.js"), IMMUTABLE);
        assert_eq!(cache_control_for("/"), REVALIDATE);
        assert_eq!(cache_control_for("/index.html"), REVALIDATE);
        assert_eq!(cache_control_for("/favicon.ico"), REVALIDATE);
    }
}
