//! What a reader may accept: scale, forced format and size limits.

use crate::{Format, Units};

/// Size limits checked from headers before anything is allocated, so a hostile upload
/// cannot make the server allocate gigabytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Most points (vertices) a scan may have.
    pub max_points: usize,
    /// Most triangles (after fan triangulation) a mesh may have.
    pub max_faces: usize,
    /// Largest input, in bytes.
    pub max_bytes: u64,
    /// Most bytes a parse may hold besides its input (the decoded points, normals,
    /// colours and triangles plus scratch such as a decompressed PCD block), whatever
    /// the file's size.
    pub max_decoded_bytes: u64,
    /// Decoded bytes allowed per byte of input, on top of `decoded_bytes_floor`: with the
    /// input itself, a parse holds at most `1 + this` times the file size (above the
    /// floor).
    pub decoded_bytes_per_input_byte: u64,
    /// Decoded bytes any file may use, however small (a highly compressed PCD of a
    /// depth image expands far more than `decoded_bytes_per_input_byte`).
    pub decoded_bytes_floor: u64,
}

impl Limits {
    /// The most bytes a parse of an `input_len`-byte file may decode into:
    /// `min(max_decoded_bytes, decoded_bytes_floor + decoded_bytes_per_input_byte * input_len)`.
    pub fn decoded_budget(&self, input_len: u64) -> u64 {
        self.decoded_bytes_floor
            .saturating_add(self.decoded_bytes_per_input_byte.saturating_mul(input_len))
            .min(self.max_decoded_bytes)
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_points: 10_000_000,
            max_faces: 20_000_000,
            max_bytes: 500_000_000,
            // 10 M points with normals and colours (270 MB) plus 20 M triangles (240 MB)
            // fit; with a 256 MiB upload held in memory a parse stays under 1 GiB.
            max_decoded_bytes: 640 << 20,
            decoded_bytes_per_input_byte: 3,
            decoded_bytes_floor: 64 << 20,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Metres per file unit (0.001 for a millimetre file).
    pub scale: f64,
    /// Read as this format instead of detecting it.
    pub format: Option<Format>,
    pub limits: Limits,
    /// Skip points with NaN/infinite coordinates instead of failing (organized PCD
    /// clouds from depth cameras mark missing pixels with NaN). Meshes never skip.
    pub drop_non_finite: bool,
    /// Fail when the scaled object is not between these sizes (largest bbox side, metres).
    pub plausible_extent: Option<(f32, f32)>,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            scale: 1.0,
            format: None,
            limits: Limits::default(),
            drop_non_finite: false,
            plausible_extent: None,
        }
    }
}

impl ReadOptions {
    pub fn with_scale(scale: f64) -> Self {
        Self {
            scale,
            ..Self::default()
        }
    }

    pub fn with_units(units: Units) -> Self {
        Self::with_scale(units.metres_per_unit())
    }
}
