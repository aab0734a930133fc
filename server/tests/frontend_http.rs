//! The built workbench over real HTTP: compressed when the browser accepts gzip,
//! content-hashed assets cached for a year, the HTML revalidated on every load.

use std::time::Duration;

use capgrasp_server::app::{self, Config};
use reqwest::header::{ACCEPT_ENCODING, CACHE_CONTROL, CONTENT_ENCODING, CONTENT_TYPE};

#[tokio::test]
async fn assets_are_compressed_and_cached_by_their_hash_html_never() {
    let tmp = tempfile::tempdir().unwrap();
    let dist = tmp.path().join("dist");
    std::fs::create_dir_all(dist.join("assets")).unwrap();
    let index =
        "<!doctype html><title>capgrasp</title><script src=\"/assets/index-3f2a9c.js\"></script>";
    std::fs::write(dist.join("index.html"), index).unwrap();
    let js = "export const workbench = 'three.js and friends';\n".repeat(400);
    std::fs::write(dist.join("assets/index-3f2a9c.js"), &js).unwrap();

    let mut c = Config::new(tmp.path().join("data"));
    c.bind = "127.0.0.1:0".parse().unwrap();
    c.workers = 0;
    c.admin_password = Some("frontend-test-password".into());
    c.shutdown_grace = Duration::from_secs(5);
    c.frontend_dir = Some(dist);
    let server = app::start(c).await.expect("server starts");
    let base = format!("http://{}", server.addr);
    let client = reqwest::Client::new();
    let get = |path: &str| {
        client
            .get(format!("{base}{path}"))
            .header(ACCEPT_ENCODING, "gzip, deflate, br")
            .send()
    };

    let r = get("/assets/index-3f2a9c.js").await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()[CONTENT_ENCODING], "gzip");
    assert_eq!(
        r.headers()[CACHE_CONTROL],
        "public, max-age=31536000, immutable"
    );
    let body = r.bytes().await.unwrap();
    assert!(
        body.len() * 10 < js.len(),
        "{} gzip bytes for {} of JavaScript",
        body.len(),
        js.len()
    );
    assert_eq!(&body[..2], &[0x1f_u8, 0x8b][..], "a gzip stream");

    for path in [
        "/",
        "/index.html",
        "/objects/3/sets/4",
        "/assets/gone-000000.js",
    ] {
        let r = get(path).await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        assert!(
            r.headers()[CONTENT_TYPE]
                .to_str()
                .unwrap()
                .starts_with("text/html"),
            "{path}"
        );
        assert_eq!(r.headers()[CACHE_CONTROL], "no-cache", "{path}");
    }

    // Without Accept-Encoding the bytes go as they are.
    let r = client
        .get(format!("{base}/assets/index-3f2a9c.js"))
        .send()
        .await
        .unwrap();
    assert!(r.headers().get(CONTENT_ENCODING).is_none());
    assert_eq!(r.text().await.unwrap(), js);

    // The API is not the frontend's: no year-long caching there.
    let r = get("/api/v1/health").await.unwrap();
    assert_ne!(
        r.headers().get(CACHE_CONTROL).map(|v| v.to_str().unwrap()),
        Some("public, max-age=31536000, immutable")
    );
    server.shutdown().await.unwrap();
}
