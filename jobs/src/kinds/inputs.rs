//! Reading a job's inputs from the store: objects (their original file, from the blob
//! store) and grasp sets.

use capgrasp_scan::{ReadOptions, Scan};
use capgrasp_store::objects::Object;
use capgrasp_store::{BlobStore, StoreError};

use crate::kind::JobFailure;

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
