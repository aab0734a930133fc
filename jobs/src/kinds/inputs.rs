//! Reading a job's inputs from the store: objects (their original file, from the blob
//! store), grasp sets and constraints, each only from the job's project.
//!
//! A row of another project is answered exactly like a missing row (the same error, the
//! same message), at enqueue ([`check_reference`]) and when a kind loads it
//! ([`object_in`], [`grasp_set_in`], [`constraint_in`]), so a payload can neither read or
//! write another project's rows nor learn which ids exist there.

use capgrasp_scan::{ReadOptions, Scan};
use capgrasp_store::constraints::{self, Constraint};
use capgrasp_store::grasp_sets::{self, GraspSet};
use capgrasp_store::objects::{self, Object};
use capgrasp_store::{BlobStore, Db, StoreError};

use crate::error::JobError;
use crate::kind::{JobFailure, Reference};

/// `found` when it exists and lies in `project` (every project for a job outside
/// projects); otherwise `NotFound(what)`, whichever of the two it was.
fn scoped<T>(
    found: Result<T, StoreError>,
    project_of: impl Fn(&T) -> i64,
    project: Option<&str>,
    what: &'static str,
) -> Result<T, StoreError> {
    let row = found?;
    match project {
        Some(p) if p != project_of(&row).to_string() => Err(StoreError::NotFound(what)),
        _ => Ok(row),
    }
}

/// Object `id` of `project`.
pub(crate) async fn object_in(
    db: &Db,
    project: Option<&str>,
    id: i64,
) -> Result<Object, StoreError> {
    scoped(
        objects::get_object(db, id).await,
        |o| o.project_id,
        project,
        "object",
    )
}

/// Grasp set `id` of `project`.
pub(crate) async fn grasp_set_in(
    db: &Db,
    project: Option<&str>,
    id: i64,
) -> Result<GraspSet, StoreError> {
    scoped(
        grasp_sets::get_grasp_set(db, id).await,
        |s| s.project_id,
        project,
        "grasp set",
    )
}

/// Constraint `id` of `project`.
pub(crate) async fn constraint_in(
    db: &Db,
    project: Option<&str>,
    id: i64,
) -> Result<Constraint, StoreError> {
    scoped(
        constraints::get(db, id).await,
        |c| c.project_id,
        project,
        "constraint",
    )
}

/// The enqueue check: the row `reference` names exists in `project`.
pub(crate) async fn check_reference(
    db: &Db,
    project: &str,
    reference: Reference,
) -> Result<(), JobError> {
    let id = reference.id();
    let found = match reference {
        Reference::Object(id) => object_in(db, Some(project), id).await.map(drop),
        Reference::GraspSet(id) => grasp_set_in(db, Some(project), id).await.map(drop),
        Reference::Constraint(id) => constraint_in(db, Some(project), id).await.map(drop),
    };
    match found {
        Ok(()) => Ok(()),
        Err(StoreError::NotFound(_)) => Err(JobError::InputNotFound {
            what: reference.what(),
            id,
        }),
        Err(StoreError::Sqlx(e)) => Err(JobError::Database(e)),
        Err(e) => Err(JobError::Corrupt(e.to_string())),
    }
}

impl From<StoreError> for JobFailure {
    fn from(e: StoreError) -> Self {
        match e {
            // The row is gone or unusable: retrying will not bring it back.
            StoreError::NotFound(_) | StoreError::Invalid(_) | StoreError::Conflict(_) => {
                JobFailure::permanent(e)
            }
            StoreError::Sqlx(_) | StoreError::Migrate(_) | StoreError::Io(_) => {
                JobFailure::retryable(e)
            }
        }
    }
}

/// The object's original file read again as it was at upload (same scale, same frame as
/// its grasps).
pub(crate) fn read_object(blobs: &BlobStore, object: &Object) -> Result<Scan, JobFailure> {
    if object.deleted_at.is_some() {
        return Err(JobFailure::permanent(format!(
            "object {} was deleted",
            object.id
        )));
    }
    let path = blobs.path_of(&object.sha256);
    let bytes = std::fs::read(&path).map_err(|e| {
        JobFailure::retryable(format!(
            "cannot read the file of object {} ({}): {e}",
            object.id,
            path.display()
        ))
    })?;
    let options = ReadOptions {
        scale: object.scale,
        drop_non_finite: true,
        ..ReadOptions::default()
    };
    let hint = format!("object.{}", object.format);
    capgrasp_scan::read_bytes(&bytes, Some(&hint), &options)
        .map_err(|e| JobFailure::permanent(format!("object {} cannot be read: {e}", object.id)))
}
