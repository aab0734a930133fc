//! The object to grasp (and an optional environment such as a table or a shelf) as
//! parry3d triangle meshes.

use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{Point3, Vector3};
use parry3d::mass_properties::MassProperties;
use parry3d::math::{Pose, Vector};
use parry3d::query::PointQuery;
use parry3d::shape::{SharedShape, TriMesh, TriMeshFlags};

use crate::convert;
use crate::error::SimError;

/// Convex pieces of an object for the physics stage, in the object frame.
pub type ConvexPieces = Vec<(Pose, SharedShape)>;

/// VHACD's voxel size (m) for the physics stage's convex pieces unless the config says
/// otherwise (`physics.vhacd_voxel_size`): fine enough for a table's 2 cm feet and legs
/// (see docs/simulation.md).
pub const DEFAULT_VHACD_VOXEL_SIZE: f64 = 0.0008;

/// VHACD's voxel resolution (voxels along the longest side) stays in this range: at
/// least parry's default, at most what decomposes in seconds.
const VHACD_RESOLUTION: std::ops::RangeInclusive<u32> = 64..=320;

/// Convex pieces computed so far, per VHACD resolution.
type PiecesByResolution = Vec<(u32, Arc<ConvexPieces>)>;

/// At most this many convex pieces per object.
const MAX_CONVEX_PIECES: u32 = 64;

/// The decomposition parry3d ships can panic inside its convex hull for some meshes
/// and resolutions (an internal error); such a panic is caught and a slightly coarser
/// resolution tried, then parry's default, then the convex hull of the whole mesh.
fn decompose(trimesh: &TriMesh, resolution: u32) -> ConvexPieces {
    let verts: Vec<Vector> = trimesh.vertices().to_vec();
    let idx = trimesh.indices().to_vec();
    let coarsest = *VHACD_RESOLUTION.start();
    let mut tries = vec![resolution, resolution - resolution / 8, coarsest];
    tries.retain(|r| *r >= coarsest);
    tries.dedup();
    for res in tries {
        let params = parry3d::transformation::vhacd::VHACDParameters {
            max_convex_hulls: MAX_CONVEX_PIECES,
            resolution: res,
            ..Default::default()
        };
        let run = std::panic::AssertUnwindSafe(|| {
            SharedShape::convex_decomposition_with_params(&verts, &idx, &params)
        });
        if let Ok(shape) = std::panic::catch_unwind(run) {
            let pieces: ConvexPieces = shape
                .as_compound()
                .map(|c| c.shapes().to_vec())
                .unwrap_or_default();
            if !pieces.is_empty() {
                return pieces;
            }
        }
    }
    SharedShape::convex_hull(&verts)
        .map(|hull| vec![(Pose::IDENTITY, hull)])
        .unwrap_or_default()
}

/// Triangle soup checks shared by the object and the environment.
fn build_trimesh(
    vertices: &[Point3<f64>],
    triangles: &[[u32; 3]],
    flags: TriMeshFlags,
) -> Result<TriMesh, SimError> {
    if vertices.is_empty() || triangles.is_empty() {
        return Err(SimError::InvalidMesh("the mesh has no triangles".into()));
    }
    if let Some(v) = vertices
        .iter()
        .find(|v| !v.coords.iter().all(|c| c.is_finite()))
    {
        return Err(SimError::InvalidMesh(format!("vertex {v} is not finite")));
    }
    let n = vertices.len() as u32;
    if let Some(t) = triangles.iter().find(|t| t.iter().any(|&i| i >= n)) {
        return Err(SimError::InvalidMesh(format!(
            "triangle {t:?} refers to a vertex beyond the {n} given"
        )));
    }
    let extent = bounds(vertices)
        .map(|(lo, hi)| (hi - lo).norm())
        .unwrap_or(0.0);
    // NaN extents fail this test too.
    if extent.is_nan() || extent <= 1e-5 {
        return Err(SimError::InvalidMesh(
            "the mesh is degenerate (no extent)".into(),
        ));
    }
    if extent > 10.0 {
        return Err(SimError::InvalidMesh(format!(
            "the mesh is {extent:.1} m across: is the scale (metres per unit) right?"
        )));
    }
    let verts: Vec<Vector> = vertices.iter().map(convert::point).collect();
    TriMesh::with_flags(verts, triangles.to_vec(), flags)
        .map_err(|e| SimError::InvalidMesh(format!("{e:?}")))
}

fn bounds(vertices: &[Point3<f64>]) -> Option<(Point3<f64>, Point3<f64>)> {
    let first = *vertices.first()?;
    Some(
        vertices
            .iter()
            .fold((first, first), |(lo, hi), v| (lo.inf(v), hi.sup(v))),
    )
}

/// A watertight-ish object mesh in metres, in the object frame the grasps refer to.
#[derive(Clone)]
pub struct ObjectMesh {
    trimesh: Arc<TriMesh>,
    vertices: Arc<Vec<Point3<f64>>>,
    triangles: Arc<Vec<[u32; 3]>>,
    lower: Point3<f64>,
    upper: Point3<f64>,
    /// Convex pieces per VHACD resolution, computed on first use.
    pieces: Arc<Mutex<PiecesByResolution>>,
    /// Mass properties of the closed mesh at unit density (None: no positive volume).
    unit_mass: Arc<OnceLock<Option<MassProperties>>>,
}

impl std::fmt::Debug for ObjectMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectMesh")
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .field("lower", &self.lower)
            .field("upper", &self.upper)
            .finish()
    }
}

impl ObjectMesh {
    /// Builds the BVH with oriented pseudo-normals (for containment) and merged
    /// duplicate vertices (OBJ/STL files often repeat them per face).
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Result<Self, SimError> {
        let flags = TriMeshFlags::ORIENTED | TriMeshFlags::MERGE_DUPLICATE_VERTICES;
        let trimesh = build_trimesh(&vertices, &triangles, flags)?;
        let (lower, upper) = bounds(&vertices).expect("checked non-empty");
        Ok(Self {
            trimesh: Arc::new(trimesh),
            vertices: Arc::new(vertices),
            triangles: Arc::new(triangles),
            lower,
            upper,
            pieces: Arc::new(Mutex::new(Vec::new())),
            unit_mass: Arc::new(OnceLock::new()),
        })
    }

    /// From a mesh read by the scan crate (already in metres); point clouds are refused.
    pub fn from_scan(scan: &capgrasp_scan::Scan) -> Result<Self, SimError> {
        if scan.triangles.is_empty() {
            return Err(SimError::InvalidMesh(
                "the file is a point cloud; evaluation needs a mesh with triangles".into(),
            ));
        }
        let v = scan
            .points
            .iter()
            .map(|p| Point3::new(p.x as f64, p.y as f64, p.z as f64))
            .collect();
        Self::new(v, scan.triangles.clone())
    }

    /// Same as [`ObjectMesh::new`] with every vertex multiplied by `scale` (metres per unit).
    pub fn scaled(
        vertices: &[Point3<f64>],
        triangles: Vec<[u32; 3]>,
        scale: f64,
    ) -> Result<Self, SimError> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(SimError::InvalidMesh(format!(
                "scale {scale} must be a positive number"
            )));
        }
        Self::new(
            vertices
                .iter()
                .map(|v| Point3::from(v.coords * scale))
                .collect(),
            triangles,
        )
    }

    /// An axis-aligned box centred at `center` (handy for tests and calibration).
    pub fn cuboid(center: Point3<f64>, half_extents: Vector3<f64>) -> Result<Self, SimError> {
        let (vertices, triangles) = box_triangles(center, half_extents);
        Self::new(vertices, triangles)
    }

    /// A UV sphere.
    pub fn sphere(
        center: Point3<f64>,
        radius: f64,
        rings: usize,
        segments: usize,
    ) -> Result<Self, SimError> {
        let (vertices, triangles) = sphere_triangles(center, radius, rings.max(3), segments.max(4));
        Self::new(vertices, triangles)
    }

    pub fn trimesh(&self) -> &TriMesh {
        &self.trimesh
    }

    pub fn vertices(&self) -> &[Point3<f64>] {
        &self.vertices
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Axis-aligned bounds (lower, upper) in metres.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        (self.lower, self.upper)
    }

    /// Whether a point (object frame) lies inside the closed surface.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.trimesh.contains_local_point(convert::point(p))
    }

    /// Mass properties of the solid the closed mesh bounds, at `density` (kg/m^3):
    /// ACRONYM's mass is volume x density. Computed once; `None` when the mesh has no
    /// positive volume (open, or facing inward).
    pub fn mass_properties(&self, density: f64) -> Option<MassProperties> {
        let unit = self.unit_mass.get_or_init(|| {
            let m = &self.trimesh;
            let mp = MassProperties::from_trimesh(1.0, m.vertices(), m.indices());
            (mp.mass() > 0.0 && mp.mass().is_finite()).then_some(mp)
        });
        unit.map(|u| {
            let d = density as f32;
            MassProperties::with_principal_inertia_frame(
                u.local_com,
                u.mass() * d,
                u.principal_inertia() * d,
                u.principal_inertia_local_frame,
            )
        })
    }

    /// Convex pieces for the physics stage at the default VHACD voxel size.
    pub fn convex_pieces(&self) -> Arc<ConvexPieces> {
        self.convex_pieces_at(self.vhacd_resolution(DEFAULT_VHACD_VOXEL_SIZE))
    }

    /// VHACD's resolution (voxels along the longest side) for voxels of about this
    /// size (m), within 64..=320.
    pub fn vhacd_resolution(&self, voxel_size: f64) -> u32 {
        let longest = (self.upper - self.lower).max();
        let n = (longest / voxel_size.max(1e-6)).round();
        (n.min(u32::MAX as f64) as u32).clamp(*VHACD_RESOLUTION.start(), *VHACD_RESOLUTION.end())
    }

    /// Convex pieces for the physics stage (VHACD at this voxel resolution), computed
    /// once per resolution and shared by clones; falls back to a coarser
    /// decomposition, then to the convex hull, if the decomposition fails.
    pub fn convex_pieces_at(&self, resolution: u32) -> Arc<ConvexPieces> {
        // Held while decomposing: other threads wait instead of decomposing too.
        let mut cache = self.pieces.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, p)) = cache.iter().find(|(r, _)| *r == resolution) {
            return p.clone();
        }
        let pieces = Arc::new(decompose(&self.trimesh, resolution));
        cache.push((resolution, pieces.clone()));
        pieces
    }
}

/// Static geometry around the object (a table top, a shelf): the open gripper must not
/// touch it, and in the physics stage it is a fixed body.
#[derive(Clone)]
pub struct Environment {
    trimesh: Arc<TriMesh>,
}

impl std::fmt::Debug for Environment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Environment")
            .field("triangles", &self.trimesh.indices().len())
            .finish()
    }
}

impl Environment {
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Result<Self, SimError> {
        let trimesh = build_trimesh(
            &vertices,
            &triangles,
            TriMeshFlags::MERGE_DUPLICATE_VERTICES,
        )?;
        Ok(Self {
            trimesh: Arc::new(trimesh),
        })
    }

    /// A horizontal table top (z up) of the given half size whose top face is at `top_z`.
    pub fn table(top_z: f64, half_size: f64) -> Result<Self, SimError> {
        let (v, t) = box_triangles(
            Point3::new(0.0, 0.0, top_z - 0.01),
            Vector3::new(half_size, half_size, 0.01),
        );
        Self::new(v, t)
    }

    pub fn trimesh(&self) -> &TriMesh {
        &self.trimesh
    }
}

/// Outward-facing (counter-clockwise seen from outside) box triangles.
pub fn box_triangles(c: Point3<f64>, h: Vector3<f64>) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let mut v = Vec::with_capacity(8);
    for i in 0..8u32 {
        let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
        let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
        let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
        v.push(c + Vector3::new(sx * h.x, sy * h.y, sz * h.z));
    }
    let t = vec![
        [0, 2, 1],
        [1, 2, 3], // -z
        [4, 5, 6],
        [5, 7, 6], // +z
        [0, 1, 4],
        [1, 5, 4], // -y
        [2, 6, 3],
        [3, 6, 7], // +y
        [0, 4, 2],
        [2, 4, 6], // -x
        [1, 3, 5],
        [3, 7, 5], // +x
    ];
    (v, t)
}

/// Outward-facing UV sphere triangles.
pub fn sphere_triangles(
    c: Point3<f64>,
    r: f64,
    rings: usize,
    segments: usize,
) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    use std::f64::consts::PI;
    let mut v = vec![c + Vector3::new(0.0, 0.0, r)];
    for i in 1..rings {
        let theta = PI * i as f64 / rings as f64;
        for j in 0..segments {
            let phi = 2.0 * PI * j as f64 / segments as f64;
            v.push(
                c + r * Vector3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                ),
            );
        }
    }
    v.push(c + Vector3::new(0.0, 0.0, -r));
    let bottom = (v.len() - 1) as u32;
    let ring = |i: usize, j: usize| (1 + (i - 1) * segments + j % segments) as u32;
    let mut t = Vec::new();
    for j in 0..segments {
        t.push([0, ring(1, j), ring(1, j + 1)]);
        t.push([bottom, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b, cc, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            t.push([a, cc, b]);
            t.push([b, cc, d]);
        }
    }
    (v, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Voxels of the requested size along the longest side, within 64..=320.
    #[test]
    fn vhacd_resolution_follows_the_voxel_size() {
        let table = ObjectMesh::cuboid(Point3::origin(), Vector3::new(0.08, 0.07, 0.1)).unwrap();
        assert_eq!(table.vhacd_resolution(0.0008), 250);
        assert_eq!(table.vhacd_resolution(0.003), 67);
        assert_eq!(table.vhacd_resolution(0.01), 64);
        assert_eq!(table.vhacd_resolution(1e-5), 320);
        let small = ObjectMesh::cuboid(Point3::origin(), Vector3::new(0.02, 0.02, 0.02)).unwrap();
        assert_eq!(small.vhacd_resolution(0.0008), 64);
        assert!(!small.convex_pieces().is_empty());
    }

    #[test]
    fn containment_inside_and_outside() {
        let m = ObjectMesh::cuboid(Point3::origin(), Vector3::new(0.02, 0.03, 0.04)).unwrap();
        assert!(m.contains(&Point3::new(0.01, 0.0, 0.0)));
        assert!(!m.contains(&Point3::new(0.03, 0.0, 0.0)));
        let s = ObjectMesh::sphere(Point3::origin(), 0.05, 12, 16).unwrap();
        assert!(s.contains(&Point3::new(0.0, 0.0, 0.04)));
        assert!(!s.contains(&Point3::new(0.0, 0.0, 0.06)));
    }

    #[test]
    fn rejects_bad_meshes() {
        assert!(ObjectMesh::new(vec![], vec![]).is_err());
        let v = vec![
            Point3::origin(),
            Point3::new(1e-3, 0.0, 0.0),
            Point3::new(0.0, 1e-3, 0.0),
        ];
        assert!(ObjectMesh::new(v.clone(), vec![[0, 1, 7]]).is_err());
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0), v[1], v[2]];
        assert!(ObjectMesh::new(nan, vec![[0, 1, 2]]).is_err());
        assert!(ObjectMesh::scaled(&v, vec![[0, 1, 2]], -1.0).is_err());
    }
}
