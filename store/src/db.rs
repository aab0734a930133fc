//! Opening the database: WAL journal, `synchronous=NORMAL` (or `FULL`, see
//! [`Durability`]), foreign keys on, a busy timeout, a file only its owner can read,
//! and the embedded migrations run at start.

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

/// How hard a commit waits for the disk. The journal is WAL either way, so the database
/// is never corrupted by a crash; the difference is what a power loss (or an OS crash)
/// can take back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Durability {
    /// `synchronous=NORMAL`: commits are durable against a crash of the process; a power
    /// loss may lose the last commits before the WAL was synced (at checkpoints). The
    /// default: writes need no fsync each.
    #[default]
    Normal,
    /// `synchronous=FULL`: every commit is synced to disk before it returns, so it
    /// survives a power loss too; each commit costs an fsync.
    Full,
}

impl std::str::FromStr for Durability {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "normal" => Ok(Self::Normal),
            "full" => Ok(Self::Full),
            other => Err(format!("durability {other:?} is not one of: normal, full")),
        }
    }
}

impl std::fmt::Display for Durability {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Normal => "normal",
            Self::Full => "full",
        })
    }
}

/// Open (creating if missing) the database at `url` (`sqlite://path` or `sqlite::memory:`)
/// and bring its schema up to date, with the default [`Durability`].
pub async fn connect(url: &str) -> Result<Db, StoreError> {
    connect_with(url, Durability::default()).await
}

/// [`connect`] with a chosen durability. A database file this creates is readable and
/// writable by its owner only (0600 on Unix), and so are its WAL and shared-memory files
/// (SQLite gives them the database file's mode).
pub async fn connect_with(url: &str, durability: Durability) -> Result<Db, StoreError> {
    let options = SqliteConnectOptions::from_str(url)?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(match durability {
            Durability::Normal => SqliteSynchronous::Normal,
            Durability::Full => SqliteSynchronous::Full,
        })
        .foreign_keys(true)
        // Writers queue behind each other instead of failing with "database is locked".
        .busy_timeout(Duration::from_secs(30));
    if !url.contains(":memory:") && !options.get_filename().as_os_str().is_empty() {
        create_private(options.get_filename())?;
    }
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(options)
        .await?;
    MIGRATOR.run(&pool).await?;
    Ok(pool)
}

/// Create the database file with mode 0600 before SQLite opens it (SQLite would create
/// it with the process's umask, usually 0644). An existing file is left as it is.
fn create_private(path: &std::path::Path) -> Result<(), StoreError> {
    let mut open = std::fs::OpenOptions::new();
    open.write(true).create_new(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut open, 0o600);
    match open.open(path) {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        // A missing parent folder: let SQLite report it with the database's name.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(StoreError::Io(e)),
    }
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
