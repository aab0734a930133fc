//! PCD (ascii, binary, binary_compressed).

use crate::read::RawScan;
use crate::{Format, Limits, ScanError};

pub(crate) fn has_magic(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(1024)];
    let text = String::from_utf8_lossy(head);
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .is_some_and(|l| l.starts_with("VERSION") || l.starts_with("FIELDS"))
        || text.starts_with("# .PCD")
}

pub(crate) fn read(_bytes: &[u8], _limits: &Limits) -> Result<RawScan, ScanError> {
    Err(ScanError::unsupported(
        Format::Pcd,
        "the PCD reader is being written",
    ))
}
