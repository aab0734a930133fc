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
    /// Largest input, in bytes (also the largest decompressed PCD payload).
    pub max_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_points: 10_000_000,
            max_faces: 20_000_000,
            max_bytes: 500_000_000,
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
