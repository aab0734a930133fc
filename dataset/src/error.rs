//! Errors of dataset generation, reading and import.

use capgrasp_models::task::Cancelled;

use crate::mesh::MeshError;
use crate::npz::NpzError;

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The caller's input (recipe, path, scale, file) is wrong.
    #[error("{0}")]
    BadInput(String),
    #[error("{what}: {source}")]
    Mesh { what: String, source: MeshError },
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// A dataset file is not in the documented format.
    #[error("{path}: {reason}")]
    Format { path: String, reason: String },
    #[error("{path}: {source}")]
    Npz { path: String, source: NpzError },
    #[error(
        "the folder {0} holds a dataset made from a different recipe; use another --out folder or delete it"
    )]
    RecipeMismatch(String),
    #[error("cancelled")]
    Cancelled(#[from] Cancelled),
}

impl DatasetError {
    pub fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        DatasetError::Io {
            path: path.display().to_string(),
            source,
        }
    }

    pub fn format(path: &std::path::Path, reason: impl Into<String>) -> Self {
        DatasetError::Format {
            path: path.display().to_string(),
            reason: reason.into(),
        }
    }

    /// Whether the error is the caller's (bad recipe or input file) rather than ours.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            DatasetError::BadInput(_) | DatasetError::Mesh { .. } | DatasetError::RecipeMismatch(_)
        )
    }
}
