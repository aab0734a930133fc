//! capgrasp-store: the SQLite database (through sqlx, migrations in `migrations/`) and the
//! content-addressed blob files beside it.
//!
//! Each module is the repository of one concept. Reads take the pool; writes that must
//! not interleave run in a `BEGIN IMMEDIATE` transaction ([`begin_immediate`]); the
//! functions a job needs inside its own completion transaction take a
//! `&mut SqliteConnection` ([`grasp_sets::insert_grasp_set`], [`activity::record`]).

pub mod activity;
pub mod annotations;
pub mod blobs;
pub mod constraints;
pub mod dashboards;
pub mod db;
pub mod grasp_sets;
pub mod idempotency;
pub mod objects;
pub mod page;
pub mod projects;
pub mod reviews;
pub mod text;
pub mod users;

pub use blobs::{BlobStore, StoredBlob};
pub use db::{Db, Durability, StoreError, WriteTx, begin_immediate, connect, connect_with, now};
pub use page::{Page, PageRequest};
pub use projects::Role;
pub use text::TextKind;

/// Whose view a listing is for: a user sees the projects they belong to; a server
/// admin sees every project.
#[derive(Debug, Clone, Copy)]
pub struct Scope {
    pub user_id: i64,
    pub all_projects: bool,
}

impl Scope {
    /// The user id to restrict to membership of, or None for an unrestricted view.
    pub fn member_filter(&self) -> Option<i64> {
        (!self.all_projects).then_some(self.user_id)
    }
}
