//! The values stored in and read from the queue: job status, records, events, filters.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::JobError;

pub type JobId = uuid::Uuid;

/// The life cycle: `queued -> running -> succeeded | failed | cancelled | dead`, with
/// `running -> queued` again when an attempt fails with a retryable error or its lease expires.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    /// Failed with an error that retrying cannot fix.
    Failed,
    Cancelled,
    /// Every one of `max_attempts` attempts failed; the errors are kept in `errors`.
    Dead,
}

impl JobStatus {
    pub const ALL: [JobStatus; 6] = [
        Self::Queued,
        Self::Running,
        Self::Succeeded,
        Self::Failed,
        Self::Cancelled,
        Self::Dead,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Succeeded => "succeeded",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
            Self::Dead => "dead",
        }
    }

    /// No further change will happen.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            Self::Succeeded | Self::Failed | Self::Cancelled | Self::Dead
        )
    }
}

impl std::fmt::Display for JobStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for JobStatus {
    type Err = JobError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|status| status.as_str() == s).ok_or_else(|| {
            JobError::InvalidRequest(format!(
                "unknown job status '{s}' (expected one of queued, running, succeeded, failed, cancelled, dead)"
            ))
        })
    }
}

/// A job to enqueue. `payload` is checked against the kind's payload type before anything
/// is stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NewJob {
    pub kind: String,
    pub payload: Value,
    /// Higher runs first; ties run in enqueue order.
    #[serde(default)]
    pub priority: i64,
    /// Attempts before the job is `dead`; the queue's default when `None`.
    #[serde(default)]
    pub max_attempts: Option<u32>,
    /// A second enqueue with the same key returns the first job (or an error if the
    /// kind or payload differ).
    #[serde(default)]
    pub idempotency_key: Option<String>,
    #[serde(default)]
    pub created_by: Option<String>,
    #[serde(default)]
    pub project_id: Option<String>,
}

impl NewJob {
    pub fn new(kind: impl Into<String>, payload: Value) -> Self {
        Self {
            kind: kind.into(),
            payload,
            priority: 0,
            max_attempts: None,
            idempotency_key: None,
            created_by: None,
            project_id: None,
        }
    }

    pub fn priority(mut self, priority: i64) -> Self {
        self.priority = priority;
        self
    }

    pub fn max_attempts(mut self, max_attempts: u32) -> Self {
        self.max_attempts = Some(max_attempts);
        self
    }

    pub fn idempotency_key(mut self, key: impl Into<String>) -> Self {
        self.idempotency_key = Some(key.into());
        self
    }

    pub fn created_by(mut self, user: impl Into<String>) -> Self {
        self.created_by = Some(user.into());
        self
    }

    pub fn project(mut self, project_id: impl Into<String>) -> Self {
        self.project_id = Some(project_id.into());
        self
    }
}

/// One failed attempt, kept in the job's error history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttemptError {
    pub attempt: u32,
    pub at: DateTime<Utc>,
    pub message: String,
}

/// A job as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    pub id: JobId,
    pub kind: String,
    pub payload: Value,
    pub status: JobStatus,
    pub priority: i64,
    /// Attempts started so far (the current one included while running).
    pub attempts: u32,
    pub max_attempts: u32,
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<DateTime<Utc>>,
    pub heartbeat_at: Option<DateTime<Utc>>,
    /// Fraction in [0, 1] of the current attempt.
    pub progress: f64,
    pub progress_message: String,
    /// What the kind's commit step returned (typically ids of the rows it wrote).
    pub result: Option<Value>,
    /// The result was written by a run that was cancelled part way.
    pub result_partial: bool,
    pub last_error: Option<String>,
    pub errors: Vec<AttemptError>,
    pub cancel_requested: bool,
    /// Not claimed before this time (retry backoff).
    pub run_after: DateTime<Utc>,
    pub idempotency_key: Option<String>,
    pub created_by: Option<String>,
    pub project_id: Option<String>,
    pub created_at: DateTime<Utc>,
    pub started_at: Option<DateTime<Utc>>,
    pub finished_at: Option<DateTime<Utc>>,
}

/// A row of `job_events`: a state change or persisted progress. `id` increases in commit
/// order and is the SSE event id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobEvent {
    pub id: i64,
    pub job_id: JobId,
    /// `queued`, `running`, `progress`, `cancel_requested`, `succeeded`, `failed`,
    /// `cancelled` or `dead`.
    pub kind: String,
    /// `{status, attempt, progress, message, ...}`; terminal events add `error`, `result`, `partial`.
    pub data: Value,
    pub created_at: DateTime<Utc>,
}

/// Which jobs [`crate::Queue::list`] returns, newest first.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JobFilter {
    pub status: Option<JobStatus>,
    pub kind: Option<String>,
    pub project_id: Option<String>,
    /// Only jobs in one of these projects (what a user may see).
    pub project_ids: Option<Vec<String>>,
    pub created_by: Option<String>,
    /// The `next_cursor` of the previous page.
    pub cursor: Option<JobId>,
    /// Page size, 1..=500 (default 50).
    pub limit: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobPage {
    pub jobs: Vec<JobRecord>,
    /// Pass as `cursor` to get the next page; `None` on the last page.
    pub next_cursor: Option<JobId>,
}
