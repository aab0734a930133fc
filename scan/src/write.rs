//! Writing a scan (in metres) in any supported format.

use std::io::Write;
use std::path::Path;

use crate::formats::{obj, pcd, ply, stl, xyz};
use crate::{Encoding, Format, Scan, ScanError};

/// A format together with its encoding, as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WriteFormat {
    PlyAscii,
    PlyBinary,
    /// Big-endian binary PLY (for interoperability tests; little endian is the norm).
    PlyBinaryBigEndian,
    PcdAscii,
    PcdBinary,
    PcdBinaryCompressed,
    Obj,
    StlAscii,
    StlBinary,
    Xyz,
}

impl WriteFormat {
    pub const ALL: [WriteFormat; 10] = [
        Self::PlyAscii,
        Self::PlyBinary,
        Self::PlyBinaryBigEndian,
        Self::PcdAscii,
        Self::PcdBinary,
        Self::PcdBinaryCompressed,
        Self::Obj,
        Self::StlAscii,
        Self::StlBinary,
        Self::Xyz,
    ];

    pub fn format(self) -> Format {
        match self {
            Self::PlyAscii | Self::PlyBinary | Self::PlyBinaryBigEndian => Format::Ply,
            Self::PcdAscii | Self::PcdBinary | Self::PcdBinaryCompressed => Format::Pcd,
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

    /// The encoding the file will have.
    pub fn encoding(self) -> Encoding {
        match self {
            Self::PlyBinary | Self::PcdBinary | Self::StlBinary => Encoding::BinaryLittleEndian,
            Self::PlyBinaryBigEndian => Encoding::BinaryBigEndian,
            Self::PcdBinaryCompressed => Encoding::BinaryCompressed,
            _ => Encoding::Ascii,
        }
    }

    /// Parse a name such as `ply`, `ply-ascii`, `pcd-binary-compressed`, `stl-ascii`.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name.to_ascii_lowercase().replace('_', "-").as_str() {
            "ply" | "ply-binary" => Self::PlyBinary,
            "ply-ascii" => Self::PlyAscii,
            "ply-binary-big-endian" => Self::PlyBinaryBigEndian,
            "pcd" | "pcd-binary" => Self::PcdBinary,
            "pcd-ascii" => Self::PcdAscii,
            "pcd-binary-compressed" => Self::PcdBinaryCompressed,
            "obj" => Self::Obj,
            "stl" | "stl-binary" => Self::StlBinary,
            "stl-ascii" => Self::StlAscii,
            "xyz" | "csv" => Self::Xyz,
            _ => return None,
        })
    }

    /// Whether this format can hold a point cloud without triangles.
    pub fn holds_clouds(self) -> bool {
        !matches!(self, Self::StlAscii | Self::StlBinary)
    }
}

/// Write `scan` (in metres) to `out`. Triangles are dropped by formats without faces
/// (PCD, XYZ); STL refuses point clouds.
pub fn write_to(scan: &Scan, format: WriteFormat, out: &mut dyn Write) -> Result<(), ScanError> {
    let io = |source| ScanError::Write {
        format: format.format(),
        source,
    };
    match format {
        WriteFormat::PlyAscii => ply::write(scan, Encoding::Ascii, out).map_err(io),
        WriteFormat::PlyBinary => ply::write(scan, Encoding::BinaryLittleEndian, out).map_err(io),
        WriteFormat::PlyBinaryBigEndian => {
            ply::write(scan, Encoding::BinaryBigEndian, out).map_err(io)
        }
        WriteFormat::PcdAscii => pcd::write(scan, Encoding::Ascii, out).map_err(io),
        WriteFormat::PcdBinary => pcd::write(scan, Encoding::BinaryLittleEndian, out).map_err(io),
        WriteFormat::PcdBinaryCompressed => {
            pcd::write(scan, Encoding::BinaryCompressed, out).map_err(io)
        }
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
