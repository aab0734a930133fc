//! `capgrasp worker`: a job worker process on the same database as `capgrasp serve`, to
//! add capacity. Runs until ctrl-c or SIGTERM, then finishes (or hands back) its jobs.

use std::path::PathBuf;
use std::time::Duration;

use capgrasp_jobs::{Queue, QueueConfig, WorkerConfig, WorkerPool, product_registry};
use capgrasp_store::BlobStore;

use super::{CliError, Report};
use crate::app::{self, Config};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Database URL (default: sqlite://<data-dir>/capgrasp.db).
    #[arg(long = "database", env = "CAPGRASP_DATABASE_URL")]
    pub database: Option<String>,
    /// The server's data folder: objects' files are read from its `blobs/` (and the
    /// database is there unless `--database` says otherwise).
    #[arg(long, default_value = "./data", env = "CAPGRASP_DATA_DIR")]
    pub data_dir: PathBuf,
    /// Jobs run at once (default: one per core).
    #[arg(long)]
    pub concurrency: Option<usize>,
    /// Seconds running jobs get to finish at shutdown before they are handed back.
    #[arg(long, default_value_t = 30)]
    pub shutdown_grace_secs: u64,
    /// `normal` or `full`: how hard this process's commits wait for the disk (see
    /// `capgrasp serve --durability`).
    #[arg(long, default_value = "normal", env = "CAPGRASP_DURABILITY")]
    pub durability: capgrasp_store::Durability,
}

pub fn run(args: Args) -> Result<Report, CliError> {
    let defaults = WorkerConfig::default();
    let concurrency = args.concurrency.unwrap_or(defaults.concurrency);
    if concurrency == 0 {
        return Err(CliError::bad_input("--concurrency must be at least 1"));
    }
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,sqlx=warn".into()),
        )
        .with_writer(std::io::stderr)
        .try_init();
    let mut config = Config::new(&args.data_dir);
    config.database_url = args.database.clone();
    if args.database.is_none() {
        std::fs::create_dir_all(&args.data_dir).map_err(|e| {
            CliError::bad_input(format!(
                "cannot create the data folder {}: {e}",
                args.data_dir.display()
            ))
        })?;
    }
    let url = config.database_url();
    let grace = Duration::from_secs(args.shutdown_grace_secs);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failed(e.into()))?;
    let result = runtime.block_on(async move {
        let blobs = BlobStore::open(args.data_dir.join("blobs")).map_err(|e| {
            CliError::bad_input(format!("cannot open the blob store in {}: {e}", args.data_dir.display()))
        })?;
        let db = capgrasp_store::connect_with(&url, args.durability)
            .await
            .map_err(|e| CliError::bad_input(format!("cannot open the database {url}: {e}")))?;
        let queue = Queue::new(db, product_registry(blobs), QueueConfig::default());
        let kinds = queue.registry().names();
        let pool = WorkerPool::start(queue, WorkerConfig { concurrency, ..defaults })
            .map_err(CliError::bad_input)?;
        let worker_id = pool.worker_id().to_owned();
        eprintln!(
            "capgrasp worker {worker_id} running {concurrency} at a time on {url} (kinds: {}; ctrl-c to stop)",
            kinds.join(", ")
        );
        app::shutdown_signal().await;
        eprintln!("shutting down: letting running jobs finish for up to {grace:?}");
        let stats = pool.shutdown(grace).await;
        Ok(Report {
            human: format!(
                "worker {worker_id} stopped: {} claimed, {} succeeded, {} failed, {} cancelled, {} retried, {} handed back",
                stats.claimed, stats.succeeded, stats.failed, stats.cancelled, stats.retried, stats.released
            ),
            json: serde_json::json!({ "worker_id": worker_id, "database": url, "stats": stats }),
        })
    });
    // Handlers of jobs handed back at shutdown stop at their next checkpoint; don't wait.
    runtime.shutdown_timeout(Duration::from_secs(2));
    result
}
