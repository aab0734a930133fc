//! capgrasp-scan: reading object scans (point clouds and meshes) into one [`Scan`] type,
//! and turning them into fixed-size clouds.
//!
//! Readers (all hand-written): PLY (ascii, binary little/big endian), PCD (ascii,
//! binary, binary_compressed), OBJ, STL ascii/binary, XYZ/CSV text. Every count a file
//! declares or contains is checked against [`Limits`] (including the memory a parse may
//! decode into, [`Limits::decoded_budget`]) before anything is allocated, and every
//! failure is a [`ScanError`] with a message for the user; nothing panics.

mod error;
mod formats;
mod options;
mod read;
pub mod sampling;
mod scan;
mod write;

pub use error::{ErrorKind, ScanError};
pub use options::{Limits, ReadOptions};
pub use read::{detect_format, read_bytes, read_path, read_path_named};
pub use sampling::{farthest_point_sample, sample_surface};
pub use scan::{DEFAULT_CLOUD_POINTS, Encoding, Format, PLAUSIBLE_EXTENT_M, Scan, Units};
pub use write::{WriteFormat, write_bytes, write_path, write_to};
