//! PLY (ascii, binary little and big endian).

use crate::read::RawScan;
use crate::{Format, Limits, ScanError};

pub(crate) fn has_magic(bytes: &[u8]) -> bool {
    bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")
}

pub(crate) fn read(_bytes: &[u8], _limits: &Limits) -> Result<RawScan, ScanError> {
    Err(ScanError::unsupported(
        Format::Ply,
        "the PLY reader is being written",
    ))
}
