//! capgrasp-jobs: the durable job queue in the SQLite database, job kinds, and the worker
//! pool that runs them.
//!
//! - [`Queue`]: enqueue (payload validated against the kind's type), get, list, cancel,
//!   live events ([`Queue::subscribe`]) and stored events ([`Queue::events_after`]).
//! - [`JobKind`] / [`Registry`]: a kind is a typed payload, a handler run on a blocking
//!   thread with a [`JobContext`] (a `capgrasp_models::task::Task`), and a commit step
//!   that writes results in the transaction that marks the job finished.
//! - [`WorkerPool`]: claims and runs jobs, in-process or as the `capgrasp worker` process.
//!
//! Guarantees and design: `docs/jobs.md`.

pub mod context;
pub mod error;
pub mod kind;
pub mod kinds;
pub mod pool;
pub mod queue;
pub mod record;
#[doc(hidden)]
pub mod testkit;

pub use context::JobContext;
pub use error::JobError;
pub use kind::{CommitContext, JobFailure, JobKind, Reference, Registry};
pub use kinds::{product_registry, product_registry_with, standard_registry};
pub use pool::{PoolSnapshot, WorkerConfig, WorkerPool};
pub use queue::{Queue, QueueConfig};
pub use record::{AttemptError, JobEvent, JobFilter, JobId, JobPage, JobRecord, JobStatus, NewJob};
