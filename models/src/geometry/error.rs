use thiserror::Error;

/// Why a geometric value was rejected. Messages are written for the person who typed it.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeometryError {
    #[error("{what} must be finite, got {value:?}")]
    NonFinite { what: &'static str, value: Vec<f64> },
    #[error("{what} must be a non-zero vector")]
    ZeroVector { what: &'static str },
    #[error("cone half-angle must be in (0, 180] degrees, got {degrees}")]
    HalfAngleOutOfRange { degrees: f64 },
    #[error("{what} is not a rigid transform: {detail}")]
    NotRigid { what: &'static str, detail: String },
}

pub(crate) fn check_finite(what: &'static str, values: &[f64]) -> Result<(), GeometryError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(GeometryError::NonFinite {
            what,
            value: values.to_vec(),
        })
    }
}
