//! Errors of the benchmark, split into the user's fault and everything else.

use capgrasp_models::task::Cancelled;

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A flag, a dataset or a results folder the user gave is unusable.
    #[error("{0}")]
    BadInput(String),
    #[error("method {method} failed on object {object}: {source}")]
    Method {
        object: String,
        method: String,
        #[source]
        source: Box<crate::method::MethodError>,
    },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cancelled")]
    Cancelled(#[from] Cancelled),
}

impl BenchError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }

    /// Whether the user can fix this by changing the input (CLI exit code 2).
    pub fn is_bad_input(&self) -> bool {
        match self {
            Self::BadInput(_) => true,
            Self::Method { source, .. } => matches!(
                **source,
                crate::method::MethodError::BadInput(_)
                    | crate::method::MethodError::Unknown { .. }
                    | crate::method::MethodError::Unavailable { .. }
            ),
            _ => false,
        }
    }
}
