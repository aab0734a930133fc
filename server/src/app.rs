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
use capgrasp_store::{BlobStore, Db};
use tokio::net::TcpListener;
use tokio::sync::watch;
use tower_http::trace::TraceLayer;

use crate::{idempotency, routes, seed};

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
    let db = capgrasp_store::connect(&config.database_url())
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
        config: Arc::new(config),
        stopping,
        stop: Arc::new(stop),
    })
}

/// The whole HTTP surface: the API under `/api/v1`, the API page, and the frontend.
pub fn router(state: AppState) -> Router {
    let body_limit = usize::try_from(state.config.max_upload_bytes)
        .unwrap_or(usize::MAX)
        .saturating_add(1024 * 1024);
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
        .merge(crate::pages::router())
        .merge(frontend)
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
    let mut stopped = state.stopping.clone();
    let app = router(state.clone());
    let http = tokio::spawn(async move {
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                let _ = stopped.wait_for(|s| *s).await;
            })
            .await
    });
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
