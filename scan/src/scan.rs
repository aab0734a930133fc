//! The one in-memory representation of every scan file: points in metres, optional
//! per-point normals and colours, and triangles for meshes.

use nalgebra::{Point3, Vector3};

use crate::ScanError;
use crate::sampling::{farthest_point_sample, sample_surface};

/// File formats capgrasp reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Ply,
    Pcd,
    Obj,
    Stl,
    /// Whitespace-, comma- or semicolon-separated text: `x y z [nx ny nz]` per line.
    Xyz,
}

impl Format {
    pub const ALL: [Format; 5] = [
        Format::Ply,
        Format::Pcd,
        Format::Obj,
        Format::Stl,
        Format::Xyz,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Ply => "PLY",
            Self::Pcd => "PCD",
            Self::Obj => "OBJ",
            Self::Stl => "STL",
            Self::Xyz => "XYZ",
        }
    }

    /// The format a file extension names (case-insensitive, without the dot).
    pub fn from_extension(ext: &str) -> Option<Self> {
        match ext.to_ascii_lowercase().as_str() {
            "ply" => Some(Self::Ply),
            "pcd" => Some(Self::Pcd),
            "obj" => Some(Self::Obj),
            "stl" => Some(Self::Stl),
            "xyz" | "csv" | "txt" | "pts" | "xyzn" | "asc" => Some(Self::Xyz),
            _ => None,
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::from_extension(s)
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the data part of a file is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
    /// PCD `binary_compressed` (LZF, column-major).
    BinaryCompressed,
}

impl Encoding {
    pub fn name(self) -> &'static str {
        match self {
            Self::Ascii => "ascii",
            Self::BinaryLittleEndian => "binary little endian",
            Self::BinaryBigEndian => "binary big endian",
            Self::BinaryCompressed => "binary compressed",
        }
    }
}

/// Length units a file may be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    #[serde(rename = "mm")]
    Millimetres,
    #[serde(rename = "cm")]
    Centimetres,
    #[serde(rename = "m")]
    Metres,
}

impl Units {
    pub fn metres_per_unit(self) -> f64 {
        match self {
            Self::Millimetres => 0.001,
            Self::Centimetres => 0.01,
            Self::Metres => 1.0,
        }
    }

    pub fn symbol(self) -> &'static str {
        match self {
            Self::Millimetres => "mm",
            Self::Centimetres => "cm",
            Self::Metres => "m",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "mm" | "millimetre" | "millimetres" | "millimeter" | "millimeters" => {
                Some(Self::Millimetres)
            }
            "cm" | "centimetre" | "centimetres" | "centimeter" | "centimeters" => {
                Some(Self::Centimetres)
            }
            "m" | "metre" | "metres" | "meter" | "meters" => Some(Self::Metres),
            _ => None,
        }
    }

    /// Guess the units of an object from its largest bounding-box extent in file units,
    /// assuming a graspable object of about 2 cm to 2 m. Only a guess: a 5-unit object
    /// may be a 5 cm toy or a 5 m car; use it to suggest `--scale`, never silently.
    pub fn guess_from_extent(extent: f64) -> Self {
        if extent <= 3.0 {
            Self::Metres
        } else if extent <= 300.0 {
            Self::Centimetres
        } else {
            Self::Millimetres
        }
    }
}

impl std::fmt::Display for Units {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.symbol())
    }
}

/// The range of object sizes (largest bounding-box extent, metres) capgrasp treats as
/// plausible for a graspable object and its surroundings.
pub const PLAUSIBLE_EXTENT_M: (f32, f32) = (0.002, 5.0);

/// A point cloud or triangle mesh, in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Vertex or point positions, metres (after scaling).
    pub points: Vec<Point3<f32>>,
    /// Unit per-point normals, when the file had them.
    pub normals: Option<Vec<Vector3<f32>>>,
    /// Per-point RGB colours, when the file had them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles as indices into `points`; empty for point clouds.
    pub triangles: Vec<[u32; 3]>,
    /// The format the scan was read from.
    pub format: Format,
    /// The encoding of the file it was read from.
    pub encoding: Encoding,
    /// Metres per file unit that were applied to the file's coordinates.
    pub scale: f64,
    /// The file's units as guessed from its extent before scaling.
    pub units_guess: Units,
}

impl Scan {
    /// A point cloud (no triangles), in metres.
    pub fn cloud(points: Vec<Point3<f32>>, normals: Option<Vec<Vector3<f32>>>) -> Self {
        let mut scan = Self {
            points,
            normals,
            colors: None,
            triangles: Vec::new(),
            format: Format::Ply,
            encoding: Encoding::BinaryLittleEndian,
            scale: 1.0,
            units_guess: Units::Metres,
        };
        scan.units_guess = Units::guess_from_extent(scan.extent() as f64);
        scan
    }

    /// A triangle mesh, in metres.
    pub fn mesh(points: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Self {
        let mut scan = Self::cloud(points, None);
        scan.triangles = triangles;
        scan
    }

    pub fn is_mesh(&self) -> bool {
        !self.triangles.is_empty()
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Axis-aligned bounding box (min, max); both at the origin for an empty scan.
    pub fn bbox(&self) -> (Point3<f32>, Point3<f32>) {
        let Some(first) = self.points.first() else {
            return (Point3::origin(), Point3::origin());
        };
        self.points
            .iter()
            .fold((*first, *first), |(lo, hi), p| (lo.inf(p), hi.sup(p)))
    }

    /// The largest side of the bounding box, metres.
    pub fn extent(&self) -> f32 {
        let (lo, hi) = self.bbox();
        (hi - lo).max()
    }

    /// Multiply every coordinate by `factor` (e.g. metres per file unit).
    pub fn scale_by(&mut self, factor: f64) -> Result<(), ScanError> {
        // Coordinates are f32: the factor must be a normal positive f32 as well.
        if !(factor >= f32::MIN_POSITIVE as f64 && factor <= f32::MAX as f64) {
            return Err(ScanError::InvalidScale(factor));
        }
        let f = factor as f32;
        if factor != 1.0 {
            // Check before changing anything, so a refused scale leaves the scan as it was.
            let overflow = self.points.iter().enumerate().find_map(|(i, p)| {
                p.coords
                    .iter()
                    .find(|c| !(**c * f).is_finite())
                    .map(|&c| (i, c))
            });
            if let Some((index, coordinate)) = overflow {
                return Err(ScanError::ScaleOverflow {
                    scale: factor,
                    index: index as u64,
                    coordinate,
                });
            }
            for p in &mut self.points {
                p.coords *= f;
            }
        }
        self.scale *= factor;
        Ok(())
    }

    /// Reject a scan whose size (after scaling) is not that of a graspable object, with a
    /// message suggesting the scale the file probably needs.
    pub fn check_extent(&self, min_m: f32, max_m: f32) -> Result<(), ScanError> {
        let extent = self.extent();
        if extent >= min_m && extent <= max_m {
            return Ok(());
        }
        let raw = extent as f64 / self.scale;
        let guess = Units::guess_from_extent(raw);
        Err(ScanError::ImplausibleExtent {
            extent_m: extent,
            min_m,
            max_m,
            suggested: guess.symbol(),
            suggested_scale: guess.metres_per_unit(),
        })
    }

    /// A cloud of `n` points: meshes are sampled uniformly over their surface (8n samples,
    /// area-weighted) then thinned by farthest point sampling; clouds are thinned by FPS
    /// (all points are kept when there are fewer than `n`). Deterministic for a seed.
    /// Normals come from the triangles for meshes and are kept for clouds that had them.
    pub fn to_cloud(&self, n: usize, seed: u64) -> Scan {
        let (points, normals, colors) = if self.is_mesh() {
            // Readers guarantee valid indices; a hand-built scan might not.
            let n_points = self.points.len();
            let valid: Vec<[u32; 3]> = self
                .triangles
                .iter()
                .copied()
                .filter(|t| t.iter().all(|&i| (i as usize) < n_points))
                .collect();
            let (dense, dense_normals) =
                sample_surface(&self.points, &valid, n.saturating_mul(8), seed);
            let keep = farthest_point_sample(&dense, n, seed ^ 0x9e37_79b9_7f4a_7c15);
            (
                keep.iter().map(|&i| dense[i]).collect(),
                Some(keep.iter().map(|&i| dense_normals[i]).collect()),
                None,
            )
        } else {
            let keep = farthest_point_sample(&self.points, n, seed);
            (
                keep.iter().map(|&i| self.points[i]).collect::<Vec<_>>(),
                self.normals
                    .as_ref()
                    .map(|ns| keep.iter().map(|&i| ns[i]).collect()),
                self.colors
                    .as_ref()
                    .map(|cs| keep.iter().map(|&i| cs[i]).collect()),
            )
        };
        Scan {
            points,
            normals,
            colors,
            triangles: Vec::new(),
            format: self.format,
            encoding: self.encoding,
            scale: self.scale,
            units_guess: self.units_guess,
        }
    }
}

/// The default number of points a mesh is reduced to (the paper's N).
pub const DEFAULT_CLOUD_POINTS: usize = 1024;
