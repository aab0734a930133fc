//! Every way reading or writing a scan can fail, as a typed error whose message tells a
//! user what is wrong with their file.

use std::path::PathBuf;

use crate::Format;

#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write the {format} output: {source}")]
    Write {
        format: Format,
        #[source]
        source: std::io::Error,
    },
    #[error("the file is empty")]
    Empty,
    #[error("unknown scan format{}: expected PLY, PCD, OBJ, STL, XYZ or CSV", name.as_ref().map(|n| format!(" for '{n}'")).unwrap_or_default())]
    UnknownFormat { name: Option<String> },
    #[error("the file is {bytes} bytes, more than the limit of {limit} bytes")]
    FileTooLarge { bytes: u64, limit: u64 },
    #[error("{format} file declares {count} {what}, more than the limit of {limit}")]
    TooLarge {
        format: Format,
        what: &'static str,
        count: u64,
        limit: u64,
    },
    /// The decoded scan would not fit the memory a parse of this file may use.
    #[error(
        "{format} file would need {needed} bytes of memory once decoded ({what}), more than \
         the {budget} bytes allowed for a file of {input} bytes"
    )]
    TooMuchMemory {
        format: Format,
        what: String,
        needed: u64,
        budget: u64,
        input: u64,
    },
    /// The data ends before what the header (or the structure) promised.
    #[error("truncated {format} file: {detail}")]
    Truncated { format: Format, detail: String },
    /// Syntax errors: a header line or a value that cannot be parsed.
    #[error("malformed {format} file: {detail}")]
    Malformed { format: Format, detail: String },
    /// Counts that contradict each other (header vs data, width*height vs points).
    #[error("inconsistent {format} file: {detail}")]
    CountMismatch { format: Format, detail: String },
    #[error(
        "{format} face {face} refers to vertex {index}, but the file has only {vertices} vertices"
    )]
    IndexOutOfRange {
        format: Format,
        face: u64,
        index: i64,
        vertices: u64,
    },
    #[error("{format} {what} {index} has a NaN or infinite coordinate{hint}")]
    NonFinite {
        format: Format,
        what: &'static str,
        index: u64,
        hint: &'static str,
    },
    #[error("unsupported {format} file: {detail}")]
    Unsupported { format: Format, detail: String },
    #[error("the {format} file holds no points")]
    NoPoints { format: Format },
    #[error(
        "invalid scale {0:e}: it must be a positive number of metres per file unit between \
         1.2e-38 and 3.4e38 (0.001 for a millimetre file)"
    )]
    InvalidScale(f64),
    /// A valid scale that takes a coordinate out of the finite `f32` range.
    #[error(
        "scale {scale:e} makes point {index} ({coordinate:e} in file units) infinite: scaled \
         coordinates must be finite metres; check the scale (0.001 for a millimetre file)"
    )]
    ScaleOverflow {
        scale: f64,
        index: u64,
        coordinate: f32,
    },
    #[error(
        "the object is {extent_m} m across after scaling, outside the plausible {min_m}..{max_m} m; \
         the file is probably in {suggested} (try --scale {suggested_scale})"
    )]
    ImplausibleExtent {
        extent_m: f32,
        min_m: f32,
        max_m: f32,
        suggested: &'static str,
        suggested_scale: f64,
    },
    #[error("cannot write {format}: {detail}")]
    CannotWrite { format: Format, detail: String },
}

/// The kind of a [`ScanError`], for tests and for mapping to API error codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    Io,
    Empty,
    UnknownFormat,
    TooLarge,
    Truncated,
    Malformed,
    CountMismatch,
    IndexOutOfRange,
    NonFinite,
    Unsupported,
    NoPoints,
    InvalidScale,
    ImplausibleExtent,
}

impl ErrorKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Io => "io",
            Self::Empty => "empty",
            Self::UnknownFormat => "unknown_format",
            Self::TooLarge => "too_large",
            Self::Truncated => "truncated",
            Self::Malformed => "malformed",
            Self::CountMismatch => "count_mismatch",
            Self::IndexOutOfRange => "index_out_of_range",
            Self::NonFinite => "non_finite",
            Self::Unsupported => "unsupported",
            Self::NoPoints => "no_points",
            Self::InvalidScale => "invalid_scale",
            Self::ImplausibleExtent => "implausible_extent",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        ALL_KINDS.iter().copied().find(|k| k.as_str() == s)
    }
}

const ALL_KINDS: [ErrorKind; 13] = [
    ErrorKind::Io,
    ErrorKind::Empty,
    ErrorKind::UnknownFormat,
    ErrorKind::TooLarge,
    ErrorKind::Truncated,
    ErrorKind::Malformed,
    ErrorKind::CountMismatch,
    ErrorKind::IndexOutOfRange,
    ErrorKind::NonFinite,
    ErrorKind::Unsupported,
    ErrorKind::NoPoints,
    ErrorKind::InvalidScale,
    ErrorKind::ImplausibleExtent,
];

impl ScanError {
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::Io { .. } | Self::Write { .. } | Self::CannotWrite { .. } => ErrorKind::Io,
            Self::Empty => ErrorKind::Empty,
            Self::UnknownFormat { .. } => ErrorKind::UnknownFormat,
            Self::FileTooLarge { .. } | Self::TooLarge { .. } | Self::TooMuchMemory { .. } => {
                ErrorKind::TooLarge
            }
            Self::Truncated { .. } => ErrorKind::Truncated,
            Self::Malformed { .. } => ErrorKind::Malformed,
            Self::CountMismatch { .. } => ErrorKind::CountMismatch,
            Self::IndexOutOfRange { .. } => ErrorKind::IndexOutOfRange,
            Self::NonFinite { .. } => ErrorKind::NonFinite,
            Self::Unsupported { .. } => ErrorKind::Unsupported,
            Self::NoPoints { .. } => ErrorKind::NoPoints,
            Self::InvalidScale(_) | Self::ScaleOverflow { .. } => ErrorKind::InvalidScale,
            Self::ImplausibleExtent { .. } => ErrorKind::ImplausibleExtent,
        }
    }

    /// True when the error is about the user's input rather than the machine (I/O).
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, Self::Io { .. } | Self::Write { .. })
    }

    pub(crate) fn malformed(format: Format, detail: impl Into<String>) -> Self {
        Self::Malformed {
            format,
            detail: detail.into(),
        }
    }

    pub(crate) fn truncated(format: Format, detail: impl Into<String>) -> Self {
        Self::Truncated {
            format,
            detail: detail.into(),
        }
    }

    pub(crate) fn mismatch(format: Format, detail: impl Into<String>) -> Self {
        Self::CountMismatch {
            format,
            detail: detail.into(),
        }
    }

    pub(crate) fn unsupported(format: Format, detail: impl Into<String>) -> Self {
        Self::Unsupported {
            format,
            detail: detail.into(),
        }
    }
}
