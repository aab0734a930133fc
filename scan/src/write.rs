//! Writing a scan (in metres) in any supported format.

use std::io::Write;
use std::path::Path;

use crate::formats::{obj, stl, xyz};
use crate::{Format, Scan, ScanError};

/// A format together with its encoding, as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WriteFormat {
    Obj,
    StlAscii,
    StlBinary,
    Xyz,
}

impl WriteFormat {
    pub const ALL: [WriteFormat; 4] = [Self::Obj, Self::StlAscii, Self::StlBinary, Self::Xyz];

    pub fn format(self) -> Format {
        match self {
            Self::Obj => Format::Obj,
            Self::StlAscii | Self::StlBinary => Format::Stl,
            Self::Xyz => Format::Xyz,
        }
    }

    /// The usual file extension.
    pub fn extension(self) -> &'static str {
        match self.format() {
            Format::Ply => "ply",
            Format::Pcd => "pcd",
            Format::Obj => "obj",
            Format::Stl => "stl",
            Format::Xyz => "xyz",
        }
    }

    /// Whether this format can hold a point cloud without triangles.
    pub fn holds_clouds(self) -> bool {
        !matches!(self, Self::StlAscii | Self::StlBinary)
    }
}

/// Write `scan` to `out`.
pub fn write_to(scan: &Scan, format: WriteFormat, out: &mut dyn Write) -> Result<(), ScanError> {
    let io = |source| ScanError::Write {
        format: format.format(),
        source,
    };
    match format {
        WriteFormat::Obj => obj::write(scan, out).map_err(io),
        WriteFormat::StlAscii => stl::write_ascii(scan, out),
        WriteFormat::StlBinary => stl::write_binary(scan, out),
        WriteFormat::Xyz => xyz::write(scan, out).map_err(io),
    }
}

pub fn write_bytes(scan: &Scan, format: WriteFormat) -> Result<Vec<u8>, ScanError> {
    let mut out = Vec::new();
    write_to(scan, format, &mut out)?;
    Ok(out)
}

pub fn write_path(scan: &Scan, format: WriteFormat, path: &Path) -> Result<(), ScanError> {
    let io = |source| ScanError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut out = std::io::BufWriter::new(file);
    write_to(scan, format, &mut out)?;
    out.flush().map_err(io)
}
