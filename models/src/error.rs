//! Errors of the networks, training and sampling code.

use thiserror::Error;

use crate::task::Cancelled;

#[derive(Debug, Error)]
pub enum ModelError {
    #[error("invalid training set: {0}")]
    BadTrainingSet(String),
    #[error("invalid configuration: {0}")]
    BadConfig(String),
    #[error("invalid input: {0}")]
    BadInput(String),
    #[error("cannot load weights from {path}: {detail}")]
    Weights { path: String, detail: String },
    #[error("i/o error on {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("tensor computation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    #[error(transparent)]
    Geometry(#[from] crate::geometry::GeometryError),
    #[error("cancelled")]
    Cancelled(#[from] Cancelled),
}

impl ModelError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
}
