//! Opening the database: WAL journal, `synchronous=NORMAL`, foreign keys on, a busy
//! timeout, and the embedded migrations run at start.

use std::str::FromStr;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

pub type Db = SqlitePool;

/// A write transaction that took SQLite's write lock at `BEGIN`.
pub type WriteTx = sqlx::Transaction<'static, sqlx::Sqlite>;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Sqlx(#[from] sqlx::Error),
    #[error("database migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("{0} not found")]
    NotFound(&'static str),
    /// The request conflicts with stored state (a duplicate name, a key in use).
    #[error("{0}")]
    Conflict(String),
    /// The values are well-typed but not acceptable (an unknown method, a zero axis).
    #[error("{0}")]
    Invalid(String),
    #[error("blob store: {0}")]
    Io(#[from] std::io::Error),
}

impl StoreError {
    /// True for unique-constraint violations, which callers turn into 409 responses.
    pub fn is_unique_violation(&self) -> bool {
        matches!(self, Self::Sqlx(sqlx::Error::Database(e)) if e.is_unique_violation())
    }
}

/// The migrations in the workspace's `migrations/` folder, compiled into the binary.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// Open (creating if missing) the database at `url` (`sqlite://path` or `sqlite::memory:`)
/// and bring its schema up to date.
pub async fn connect(url: &str) -> Result<Db, StoreError> {
    let options = SqliteConnectOptions::from_str(url)?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        // Writers queue behind each other instead of failing with "database is locked".
        .busy_timeout(Duration::from_secs(30));
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(options)
        .await?;
    MIGRATOR.run(&pool).await?;
    Ok(pool)
}

/// Start a transaction holding the write lock from its first statement. A deferred
/// transaction that reads and then writes can fail with SQLITE_BUSY without waiting
/// on the busy timeout; `BEGIN IMMEDIATE` queues on it instead.
pub async fn begin_immediate(db: &Db) -> Result<WriteTx, StoreError> {
    Ok(db.begin_with("BEGIN IMMEDIATE").await?)
}

/// The current time in the format the schema's defaults use.
pub fn now() -> String {
    chrono::Utc::now()
        .format("%Y-%m-%dT%H:%M:%S%.3fZ")
        .to_string()
}
