//! Job kinds: a typed payload (validated at enqueue), a handler that runs on a blocking
//! thread, and a commit step that writes the kind's results in the same transaction that
//! marks the job finished.

use std::any::Any;
use std::collections::BTreeMap;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use serde::de::DeserializeOwned;
use serde_json::Value;
use sqlx::SqliteConnection;

use capgrasp_models::task::Cancelled;

use crate::context::JobContext;
use crate::record::JobId;

/// Why an attempt did not produce an output.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum JobFailure {
    /// The handler stopped because [`capgrasp_models::task::Task::is_cancelled`] said so.
    #[error("cancelled")]
    Cancelled,
    /// A transient failure: the job is retried with backoff until `max_attempts`.
    #[error("{0}")]
    Retryable(String),
    /// Retrying cannot help (bad input discovered late, missing object): the job is `failed`.
    #[error("{0}")]
    Permanent(String),
}

impl JobFailure {
    pub fn retryable(message: impl std::fmt::Display) -> Self {
        Self::Retryable(message.to_string())
    }

    pub fn permanent(message: impl std::fmt::Display) -> Self {
        Self::Permanent(message.to_string())
    }
}

impl From<Cancelled> for JobFailure {
    fn from(_: Cancelled) -> Self {
        Self::Cancelled
    }
}

impl From<sqlx::Error> for JobFailure {
    fn from(e: sqlx::Error) -> Self {
        Self::Retryable(format!("database error: {e}"))
    }
}

/// A stored row a payload names by id. The queue checks at enqueue that each one belongs
/// to the job's project (a row of another project is refused exactly like a missing
/// one), and the kinds load them through the same check when they run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reference {
    Object(i64),
    GraspSet(i64),
    Constraint(i64),
}

impl Reference {
    /// What the row is, as error messages name it (`"object"`, `"grasp set"`, ...).
    pub fn what(self) -> &'static str {
        match self {
            Reference::Object(_) => "object",
            Reference::GraspSet(_) => "grasp set",
            Reference::Constraint(_) => "constraint",
        }
    }

    pub fn id(self) -> i64 {
        match self {
            Reference::Object(id) | Reference::GraspSet(id) | Reference::Constraint(id) => id,
        }
    }
}

/// What the commit step gets: the open transaction and which job it finishes.
pub struct CommitContext<'a> {
    /// The transaction that also marks the job finished: write results here only.
    pub conn: &'a mut SqliteConnection,
    pub job_id: JobId,
    pub project_id: Option<&'a str>,
    pub created_by: Option<&'a str>,
    /// The run was cancelled part way and returned what it had: mark the rows as partial.
    pub partial: bool,
}

/// One kind of job.
pub trait JobKind: Send + Sync + 'static {
    /// The payload as the API receives it. Use `#[serde(deny_unknown_fields)]` so a typo
    /// is an error at enqueue.
    type Payload: DeserializeOwned + Send + 'static;
    /// What the handler computed, handed to [`JobKind::commit`].
    type Output: Send + 'static;

    /// The name clients use (`"sample"`, `"train"`, ...).
    fn name(&self) -> &'static str;

    /// At most this many jobs of this kind run at once across all workers on the database.
    fn concurrency_limit(&self) -> Option<u32> {
        None
    }

    /// Whether a job of this kind takes the machine for long (every core, minutes to
    /// hours) or writes to the server's data folder. The server decides who may enqueue
    /// such kinds.
    fn heavy(&self) -> bool {
        false
    }

    /// Checks beyond the payload's type (ranges, consistency), run at enqueue. `project`
    /// is the project the job is placed in (`None` for a job outside projects).
    fn validate(&self, _payload: &Self::Payload, _project: Option<&str>) -> Result<(), String> {
        Ok(())
    }

    /// The stored rows the payload names. At enqueue the queue refuses the job unless
    /// every one exists in the job's project.
    fn references(&self, _payload: &Self::Payload) -> Vec<Reference> {
        Vec::new()
    }

    /// The work, on a blocking thread. Report progress and check cancellation through
    /// `ctx` at least once per second. A cancelled run may return `Ok` with what it has;
    /// it is then committed as a partial result.
    fn run(&self, payload: Self::Payload, ctx: &JobContext) -> Result<Self::Output, JobFailure>;

    /// Write the output's rows inside `cx.conn` and return the job's `result` JSON
    /// (typically the ids of what was written). Runs in the transaction that marks the
    /// job finished, so results and completion commit together or not at all.
    fn commit(
        &self,
        output: Self::Output,
        cx: &mut CommitContext<'_>,
    ) -> impl Future<Output = Result<Value, JobFailure>> + Send;
}

pub(crate) type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;
pub(crate) type ErasedOutput = Box<dyn Any + Send>;

/// A [`JobKind`] with its types erased, so the registry can hold all kinds together.
pub(crate) trait ErasedKind: Send + Sync {
    fn concurrency_limit(&self) -> Option<u32>;
    fn heavy(&self) -> bool;
    /// Parse and validate; the rows the payload names.
    fn check(&self, payload: &Value, project: Option<&str>) -> Result<Vec<Reference>, String>;
    fn run(&self, payload: Value, ctx: &JobContext) -> Result<ErasedOutput, JobFailure>;
    fn commit<'a>(
        &'a self,
        output: ErasedOutput,
        cx: &'a mut CommitContext<'_>,
    ) -> BoxFuture<'a, Result<Value, JobFailure>>;
}

struct Erased<K>(K);

impl<K: JobKind> Erased<K> {
    fn parse(payload: Value) -> Result<K::Payload, String> {
        serde_json::from_value(payload).map_err(|e| e.to_string())
    }
}

impl<K: JobKind> ErasedKind for Erased<K> {
    fn concurrency_limit(&self) -> Option<u32> {
        self.0.concurrency_limit()
    }

    fn heavy(&self) -> bool {
        self.0.heavy()
    }

    fn check(&self, payload: &Value, project: Option<&str>) -> Result<Vec<Reference>, String> {
        let typed = Self::parse(payload.clone())?;
        self.0.validate(&typed, project)?;
        Ok(self.0.references(&typed))
    }

    fn run(&self, payload: Value, ctx: &JobContext) -> Result<ErasedOutput, JobFailure> {
        // Validated at enqueue; this fails only if the payload type changed since.
        let typed = Self::parse(payload)
            .map_err(|e| JobFailure::permanent(format!("stored payload no longer valid: {e}")))?;
        let output = self.0.run(typed, ctx)?;
        Ok(Box::new(output))
    }

    fn commit<'a>(
        &'a self,
        output: ErasedOutput,
        cx: &'a mut CommitContext<'_>,
    ) -> BoxFuture<'a, Result<Value, JobFailure>> {
        Box::pin(async move {
            let output = output
                .downcast::<K::Output>()
                .map_err(|_| JobFailure::permanent("internal error: job output of another kind"))?;
            self.0.commit(*output, cx).await
        })
    }
}

/// The job kinds a queue accepts and its workers run, by name.
#[derive(Clone, Default)]
pub struct Registry {
    kinds: BTreeMap<&'static str, Arc<dyn ErasedKind>>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("kinds", &self.names())
            .finish()
    }
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a kind; a kind of the same name is replaced.
    pub fn register<K: JobKind>(&mut self, kind: K) -> &mut Self {
        self.kinds.insert(kind.name(), Arc::new(Erased(kind)));
        self
    }

    pub fn with<K: JobKind>(mut self, kind: K) -> Self {
        self.register(kind);
        self
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.kinds.keys().copied().collect()
    }

    pub fn contains(&self, name: &str) -> bool {
        self.kinds.contains_key(name)
    }

    pub fn concurrency_limit(&self, name: &str) -> Option<u32> {
        self.kinds
            .get(name)
            .and_then(|kind| kind.concurrency_limit())
    }

    /// Whether `name` is a [`JobKind::heavy`] kind (false for an unknown name).
    pub fn is_heavy(&self, name: &str) -> bool {
        self.kinds.get(name).is_some_and(|kind| kind.heavy())
    }

    pub(crate) fn get(&self, name: &str) -> Option<&Arc<dyn ErasedKind>> {
        self.kinds.get(name)
    }

    /// `{"kind": limit-or-null}` for the claim statement.
    pub(crate) fn limits_json(&self) -> String {
        let map: serde_json::Map<String, Value> = self
            .kinds
            .iter()
            .map(|(name, kind)| {
                (
                    (*name).to_owned(),
                    kind.concurrency_limit().map_or(Value::Null, Value::from),
                )
            })
            .collect();
        Value::Object(map).to_string()
    }
}
