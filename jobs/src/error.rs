//! Errors returned to callers of the queue (the REST API maps them to HTTP statuses).

use crate::record::JobId;

#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// No job kind of this name is registered (HTTP 422).
    #[error("unknown job kind '{kind}' (known kinds: {})", known.join(", "))]
    UnknownKind { kind: String, known: Vec<String> },
    /// The payload does not match the kind's payload type or fails its validation (HTTP 422).
    #[error("invalid payload for job kind '{kind}': {message}")]
    InvalidPayload { kind: String, message: String },
    /// A request parameter is out of range, e.g. `max_attempts = 0` or a bad cursor (HTTP 422).
    #[error("{0}")]
    InvalidRequest(String),
    /// The idempotency key was used before for a different job (HTTP 422).
    #[error(
        "idempotency key '{key}' was already used for job {existing} with a different kind or payload"
    )]
    IdempotencyConflict { key: String, existing: JobId },
    /// A row the payload names does not exist in the job's project (HTTP 404, worded
    /// like a missing row: the same answer whether it is absent or another project's).
    #[error("no {what} {id} in the job's project")]
    InputNotFound { what: &'static str, id: i64 },
    /// No job with this id (HTTP 404).
    #[error("job {0} not found")]
    NotFound(JobId),
    /// A row that this version cannot read (HTTP 500).
    #[error("stored job is unreadable: {0}")]
    Corrupt(String),
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
}

impl JobError {
    /// Whether the caller's request is at fault (4xx) rather than the server (5xx).
    pub fn is_client_error(&self) -> bool {
        !matches!(self, Self::Corrupt(_) | Self::Database(_))
    }
}
