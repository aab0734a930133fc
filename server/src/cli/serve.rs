//! `capgrasp serve`: the web service with its in-process job workers.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use super::{CliError, Report};
use crate::app::{self, Config};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8080", env = "CAPGRASP_BIND")]
    pub bind: SocketAddr,
    /// Folder for the database and the uploaded files.
    #[arg(long, default_value = "./data", env = "CAPGRASP_DATA_DIR")]
    pub data_dir: PathBuf,
    /// Database URL (default: sqlite://<data-dir>/capgrasp.db).
    #[arg(long = "database", env = "CAPGRASP_DATABASE_URL")]
    pub database: Option<String>,
    /// In-process job workers (default: one per core; 0 for none).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Largest accepted upload, in MiB.
    #[arg(long, default_value_t = 256)]
    pub max_upload_mib: u64,
    /// Uploads parsed at once (default: one per core, at most 4); more wait for a slot.
    #[arg(long)]
    pub max_parses: Option<usize>,
    /// Seconds an upload waits for a parse slot before it gets 503 with Retry-After.
    #[arg(long, default_value_t = 30)]
    pub parse_wait_secs: u64,
    /// The built frontend to serve at `/`.
    #[arg(long, default_value = "frontend/dist")]
    pub frontend: PathBuf,
    /// Do not create the demo project at first start.
    #[arg(long)]
    pub no_demo: bool,
    /// Mark cookies Secure even on a loopback address (on by default elsewhere).
    #[arg(long)]
    pub secure_cookies: bool,
    /// Who may run the heavy job kinds (generate-dataset, train, benchmark).
    #[arg(
        long,
        value_enum,
        default_value = "admins",
        env = "CAPGRASP_HEAVY_JOBS"
    )]
    pub heavy_jobs: crate::routes::jobs::HeavyJobs,
    /// Seconds a client has to send a request head (also how long an idle keep-alive
    /// connection stays open).
    #[arg(long, default_value_t = 30, env = "CAPGRASP_HEADER_TIMEOUT_SECS")]
    pub header_timeout_secs: u64,
    /// Longest pause, in seconds, between two chunks of a request body.
    #[arg(long, default_value_t = 30, env = "CAPGRASP_BODY_IDLE_TIMEOUT_SECS")]
    pub body_idle_timeout_secs: u64,
    /// Longest time, in seconds, a whole request body may take (an upload at the limit
    /// must arrive within it).
    #[arg(long, default_value_t = 900, env = "CAPGRASP_BODY_TIMEOUT_SECS")]
    pub body_timeout_secs: u64,
    /// `normal` (commits survive a crash of the process; a power loss may take back the
    /// last ones) or `full` (every commit is synced to disk: survives a power loss, costs
    /// an fsync per commit).
    #[arg(long, default_value = "normal", env = "CAPGRASP_DURABILITY")]
    pub durability: capgrasp_store::Durability,
}

pub fn run(args: Args) -> Result<Report, CliError> {
    if args.max_upload_mib == 0 {
        return Err(CliError::bad_input("--max-upload-mib must be at least 1"));
    }
    for (flag, secs) in [
        ("--header-timeout-secs", args.header_timeout_secs),
        ("--body-idle-timeout-secs", args.body_idle_timeout_secs),
        ("--body-timeout-secs", args.body_timeout_secs),
    ] {
        if secs == 0 {
            return Err(CliError::bad_input(format!("{flag} must be at least 1")));
        }
    }
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,sqlx=warn,tower_http=info".into()),
        )
        .with_writer(std::io::stderr)
        .try_init();
    let mut config = Config::new(&args.data_dir);
    config.bind = args.bind;
    config.database_url = args.database;
    if let Some(w) = args.workers {
        config.workers = w;
    }
    config.max_upload_bytes = args.max_upload_mib * 1024 * 1024;
    if let Some(p) = args.max_parses {
        if p == 0 {
            return Err(CliError::bad_input("--max-parses must be at least 1"));
        }
        config.max_concurrent_parses = p;
    }
    config.parse_wait = std::time::Duration::from_secs(args.parse_wait_secs);
    config.frontend_dir = Some(args.frontend);
    config.secure_cookies = args.secure_cookies || !args.bind.ip().is_loopback();
    config.seed_demo = !args.no_demo;
    config.heavy_jobs = args.heavy_jobs;
    config.header_timeout = Duration::from_secs(args.header_timeout_secs);
    config.body_idle_timeout = Duration::from_secs(args.body_idle_timeout_secs);
    config.body_timeout = Duration::from_secs(args.body_timeout_secs);
    config.durability = args.durability;
    config.admin_password = std::env::var("CAPGRASP_ADMIN_PASSWORD")
        .ok()
        .filter(|s| !s.is_empty());
    config.admin_token = std::env::var("CAPGRASP_ADMIN_TOKEN")
        .ok()
        .filter(|s| !s.is_empty());
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failed(e.into()))?;
    runtime.block_on(async move {
        let server = app::start(config).await.map_err(CliError::Failed)?;
        let addr = server.addr;
        if let Some(seed) = &server.seed {
            match &seed.generated_password {
                Some(p) => eprintln!(
                    "First start: created user '{}' with password {p} (shown only now; set CAPGRASP_ADMIN_PASSWORD to choose it).",
                    seed.admin_username
                ),
                None => eprintln!("First start: created user '{}'.", seed.admin_username),
            }
        }
        eprintln!("capgrasp is serving on http://{addr} (ctrl-c to stop)");
        app::shutdown_signal().await;
        eprintln!("shutting down: finishing in-flight requests");
        server.shutdown().await.map_err(CliError::Failed)?;
        Ok(Report {
            human: format!("capgrasp stopped (was serving on http://{addr})"),
            json: serde_json::json!({"stopped": true, "addr": addr.to_string()}),
        })
    })
}
