//! The web service: configuration, shared state, the router and a server that shuts
//! down gracefully (in-flight requests finish, workers hand their jobs back).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::StatusCode;
use axum::response::Html;
use capgrasp_jobs::{Queue, QueueConfig, WorkerConfig, WorkerPool};
use capgrasp_store::{BlobStore, Db, Durability};
use tokio::net::TcpListener;
use tokio::sync::watch;
use tower_http::trace::TraceLayer;

use crate::throttle::{LoginThrottle, LoginThrottleConfig};
use crate::{auth, idempotency, protect, routes, seed};

/// Everything `capgrasp serve` can be told.
#[derive(Debug, Clone)]
pub struct Config {
    pub bind: SocketAddr,
    /// Holds `capgrasp.db` (unless `database_url` says otherwise) and `blobs/`.
    pub data_dir: PathBuf,
    /// `sqlite://...`; defaults to `<data_dir>/capgrasp.db`.
    pub database_url: Option<String>,
    /// In-process job workers; 0 runs none (a separate `capgrasp worker` can).
    pub workers: usize,
    /// Largest accepted upload, bytes.
    pub max_upload_bytes: u64,
    /// The built frontend (`frontend/dist`), served at `/` when it exists.
    pub frontend_dir: Option<PathBuf>,
    /// Mark cookies `Secure` (off only for a loopback bind, where browsers use http).
    pub secure_cookies: bool,
    /// Password of the admin created at first start; a random one is printed otherwise.
    pub admin_password: Option<String>,
    /// Becomes an API token of the admin created at first start.
    pub admin_token: Option<String>,
    /// Create the demo project and object at first start.
    pub seed_demo: bool,
    /// How long shutdown waits for in-flight requests and running jobs.
    pub shutdown_grace: Duration,
    /// Who may enqueue `generate-dataset`, `train` and `benchmark`.
    pub heavy_jobs: routes::jobs::HeavyJobs,
    /// Uploads parsed at once (each holds its file and decoded scan in memory, up to
    /// about 4x the upload limit); more wait for a slot.
    pub max_concurrent_parses: usize,
    /// How long an upload waits for a parse slot before it gets 503 with Retry-After.
    pub parse_wait: Duration,
    /// Time a client has to send a complete request head, counted from when the server
    /// starts waiting for it: after the connection opens, and between the requests of a
    /// keep-alive connection (so it is the idle timeout of those too).
    pub header_timeout: Duration,
    /// The longest pause between two chunks of a request body.
    pub body_idle_timeout: Duration,
    /// The longest time a whole request body may take.
    pub body_timeout: Duration,
    /// How long an Idempotency-Key stays "in flight" without its process renewing it
    /// (a retry after a crash runs once it has passed).
    pub idempotency_lease: Duration,
    /// `synchronous=NORMAL` or `FULL` for the database.
    pub durability: Durability,
    /// When failed logins start to be held back.
    pub login_throttle: LoginThrottleConfig,
}

impl Config {
    /// Defaults for a data folder: loopback on port 8080, one worker per core.
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: data_dir.into(),
            database_url: None,
            workers: std::thread::available_parallelism().map_or(1, |n| n.get()),
            max_upload_bytes: 256 * 1024 * 1024,
            frontend_dir: None,
            secure_cookies: false,
            admin_password: None,
            admin_token: None,
            seed_demo: true,
            shutdown_grace: Duration::from_secs(30),
            heavy_jobs: routes::jobs::HeavyJobs::Admins,
            max_concurrent_parses: std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .clamp(1, 4),
            parse_wait: Duration::from_secs(30),
            header_timeout: Duration::from_secs(30),
            body_idle_timeout: Duration::from_secs(30),
            body_timeout: Duration::from_secs(15 * 60),
            idempotency_lease: Duration::from_secs(30),
            durability: Durability::default(),
            login_throttle: LoginThrottleConfig::default(),
        }
    }

    pub fn database_url(&self) -> String {
        self.database_url
            .clone()
            .unwrap_or_else(|| format!("sqlite://{}", self.data_dir.join("capgrasp.db").display()))
    }
}

/// What every handler can reach. Cheap to clone.
#[derive(Clone)]
pub struct AppState {
    pub db: Db,
    pub blobs: BlobStore,
    pub queue: Queue,
    pub config: Arc<Config>,
    /// Failed logins per username and address.
    pub login_throttle: Arc<LoginThrottle>,
    /// Flips to true when the server begins to stop; long-lived responses (SSE) end.
    pub stopping: watch::Receiver<bool>,
    stop: Arc<watch::Sender<bool>>,
    /// Parse slots, `config.max_concurrent_parses` of them.
    pub parses: Arc<tokio::sync::Semaphore>,
}

impl AppState {
    /// Begin stopping: the listener closes and event streams end.
    pub fn stop(&self) {
        let _ = self.stop.send(true);
    }
}

/// Open the database and blob store (creating both on first start).
pub async fn open_state(config: Config) -> anyhow::Result<AppState> {
    std::fs::create_dir_all(&config.data_dir).with_context(|| {
        format!(
            "cannot create the data folder {}",
            config.data_dir.display()
        )
    })?;
    let db = capgrasp_store::connect_with(&config.database_url(), config.durability)
        .await
        .with_context(|| format!("cannot open the database {}", config.database_url()))?;
    let blobs =
        BlobStore::open(config.data_dir.join("blobs")).context("cannot open the blob store")?;
    // Every kind this build runs, reading objects' files from the same blob store.
    let queue = Queue::new(
        db.clone(),
        capgrasp_jobs::kinds::product_registry(blobs.clone()),
        QueueConfig::default(),
    );
    let (stop, stopping) = watch::channel(false);
    let parses = Arc::new(tokio::sync::Semaphore::new(
        config.max_concurrent_parses.max(1),
    ));
    Ok(AppState {
        parses,
        db,
        blobs,
        queue,
        login_throttle: Arc::new(LoginThrottle::new(config.login_throttle.clone())),
        config: Arc::new(config),
        stopping,
        stop: Arc::new(stop),
    })
}

/// The whole HTTP surface: the API under `/api/v1`, the API page, the dashboards and
/// the frontend, behind the protections every request passes (outermost first):
/// tracing, security headers, the early 413 on a declared length over the limit, body
/// timeouts, and the reading of a form's CSRF token for cookie-authenticated posts.
pub fn router(state: AppState) -> Router {
    let body_limit =
        usize::try_from(protect::body_limit(state.config.max_upload_bytes)).unwrap_or(usize::MAX);
    let api = routes::api_router()
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            idempotency::layer,
        ))
        .layer(DefaultBodyLimit::max(body_limit))
        .fallback(|| async { crate::error::ApiError::not_found("route") });
    let frontend: Router<AppState> = match &state.config.frontend_dir {
        Some(dir) if dir.join("index.html").is_file() => crate::frontend::router(dir),
        _ => Router::new().fallback(|| async { (StatusCode::OK, Html(FALLBACK_PAGE)) }),
    };
    Router::new()
        .nest("/api/v1", api)
        .route("/api/docs", axum::routing::get(crate::openapi::docs_page))
        .route(
            "/api/docs.js",
            axum::routing::get(crate::openapi::docs_script),
        )
        .merge(crate::pages::router())
        .merge(frontend)
        .layer(axum::middleware::from_fn(auth::form_csrf))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            protect::body_timeouts,
        ))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            protect::declared_length,
        ))
        .layer(axum::middleware::from_fn(protect::security_headers))
        .layer(TraceLayer::new_for_http())
        .with_state(state)
}

const FALLBACK_PAGE: &str = r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>capgrasp</title>
<style>body{font:16px/1.5 system-ui,sans-serif;max-width:40rem;margin:4rem auto;padding:0 1rem}</style>
</head><body><h1>capgrasp</h1>
<p>The server is running, but the web frontend has not been built.
Build it with <code>npm --prefix frontend ci &amp;&amp; npm --prefix frontend run build</code>
and restart the server.</p>
<p>The REST API is at <a href="/api/v1/health"><code>/api/v1</code></a>;
its reference is at <a href="/api/docs">/api/docs</a>.</p>
</body></html>"#;

/// A server running on its own tasks.
pub struct RunningServer {
    pub addr: SocketAddr,
    pub state: AppState,
    /// What first start printed (the admin password), if this was the first start.
    pub seed: Option<seed::SeedReport>,
    http: tokio::task::JoinHandle<std::io::Result<()>>,
    workers: Option<WorkerPool>,
}

impl RunningServer {
    /// Stop accepting connections, let in-flight requests finish, hand running jobs back.
    pub async fn shutdown(self) -> anyhow::Result<()> {
        self.state.stop();
        let grace = self.state.config.shutdown_grace;
        match tokio::time::timeout(grace, self.http).await {
            Ok(joined) => joined.context("the HTTP task panicked")??,
            Err(_) => tracing::warn!("in-flight requests did not finish within {grace:?}"),
        }
        if let Some(pool) = self.workers {
            pool.shutdown(grace).await;
        }
        self.state.db.close().await;
        Ok(())
    }
}

/// Open the data folder, seed it on first start, bind and serve until `shutdown`.
pub async fn start(config: Config) -> anyhow::Result<RunningServer> {
    let bind = config.bind;
    let workers = config.workers;
    let state = open_state(config).await?;
    let seed = seed::first_start(&state).await?;
    let listener = TcpListener::bind(bind)
        .await
        .with_context(|| format!("cannot listen on {bind}"))?;
    let addr = listener.local_addr()?;
    let stopped = state.stopping.clone();
    let app = router(state.clone());
    let header_timeout = state.config.header_timeout;
    let http = tokio::spawn(serve(listener, app, header_timeout, stopped));
    let worker_count = workers;
    let workers = if workers > 0 {
        Some(WorkerPool::start(
            state.queue.clone(),
            WorkerConfig {
                concurrency: workers,
                ..WorkerConfig::default()
            },
        )?)
    } else {
        None
    };
    tracing::info!(%addr, workers = worker_count, "capgrasp is serving");
    Ok(RunningServer {
        addr,
        state,
        seed,
        http,
        workers,
    })
}

/// Serve `app` over HTTP/1.1 on `listener` until `stopping` turns true, then wait for
/// the open connections to finish their requests. A connection gets `header_timeout` to
/// send each request head (the first, and the next one on a keep-alive connection);
/// each request carries the peer's address as `ConnectInfo<SocketAddr>`.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    header_timeout: Duration,
    mut stopping: watch::Receiver<bool>,
) -> std::io::Result<()> {
    use hyper_util::rt::{TokioIo, TokioTimer};
    use tower::ServiceExt as _;

    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(header_timeout);
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(c) => c,
                Err(e) => {
                    // Out of file descriptors and the like: wait instead of spinning.
                    tracing::warn!(error = %e, "accepting a connection failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            // The watch guard must not live across the loop's awaits (it is not Send).
            _ = async { stopping.wait_for(|s| *s).await.is_ok() } => break,
        };
        let app = app.clone();
        let service =
            hyper::service::service_fn(move |mut req: hyper::Request<hyper::body::Incoming>| {
                req.extensions_mut()
                    .insert(axum::extract::ConnectInfo(peer));
                app.clone().oneshot(req)
            });
        // No protocol upgrades: the API has no WebSockets (live updates are SSE).
        let conn = builder.serve_connection(TokioIo::new(stream), service);
        let conn = graceful.watch(conn);
        tokio::spawn(async move {
            if let Err(e) = conn.await {
                tracing::debug!(error = %e, %peer, "connection ended with an error");
            }
        });
    }
    drop(listener);
    graceful.shutdown().await;
    Ok(())
}

/// Resolves on ctrl-c or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
