//! Triangle meshes of objects: validation (closed, consistently oriented, positive
//! volume), transforms, and the parry3d shapes used for ray casting and containment.
//!
//! An [`ObjectMesh`] is one or more closed parts. A union of primitives (a mug body and
//! its handle) is stored as overlapping closed parts rather than a boolean-merged
//! surface: every part is watertight and outward-oriented, the solid is the union of
//! the parts' interiors, and [`ObjectMesh::contains`] answers for the union.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::math::Vector as PVec;
use parry3d::query::{PointQuery, Ray, RayCast};
use parry3d::shape::{TriMesh, TriMeshFlags};
use serde::{Deserialize, Serialize};

/// Why a mesh is not usable as an object.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MeshError {
    #[error("the mesh has no triangles")]
    Empty,
    #[error("triangle {triangle} refers to vertex {index} but the mesh has {count} vertices")]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        count: usize,
    },
    #[error("vertex {0} has a non-finite coordinate")]
    NonFinite(usize),
    #[error("the mesh is not closed: edge ({0}, {1}) borders {2} triangle(s) instead of 2")]
    NotClosed(u32, u32, usize),
    #[error("the mesh is not consistently oriented: directed edge ({0}, {1}) appears twice")]
    NotOriented(u32, u32),
    #[error("the mesh encloses no volume (signed volume {0:.3e} m^3)")]
    NoVolume(f64),
    #[error("cannot build the collision structure: {0}")]
    Collision(String),
}

/// A triangle mesh in metres. Triangles are counter-clockwise seen from outside.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    pub vertices: Vec<Point3<f32>>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    pub fn new(vertices: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        let m = Self {
            vertices,
            triangles,
        };
        m.check_indices()?;
        Ok(m)
    }

    /// Indices in range, coordinates finite, at least one triangle.
    pub fn check_indices(&self) -> Result<(), MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if let Some(i) = self
            .vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(MeshError::NonFinite(i));
        }
        let count = self.vertices.len();
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= count) {
                return Err(MeshError::IndexOutOfRange {
                    triangle: t,
                    index,
                    count,
                });
            }
        }
        Ok(())
    }

    /// Signed enclosed volume (positive for an outward-oriented closed mesh), m^3.
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize].coords.cast::<f64>());
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize].coords.cast::<f64>());
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }

    /// Axis-aligned bounds (min, max).
    pub fn bounds(&self) -> (Point3<f32>, Point3<f32>) {
        let mut lo = Point3::new(f32::INFINITY, f32::INFINITY, f32::INFINITY);
        let mut hi = -lo;
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    /// Every undirected edge borders exactly two triangles, which traverse it in
    /// opposite directions (a closed 2-manifold, consistently oriented), and the
    /// enclosed volume is positive (normals point outward).
    pub fn check_closed_oriented(&self) -> Result<(), MeshError> {
        self.check_indices()?;
        let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let e = (t[k], t[(k + 1) % 3]);
                *directed.entry(e).or_default() += 1;
            }
        }
        for (&(a, b), &n) in &directed {
            if n > 1 {
                return Err(MeshError::NotOriented(a, b));
            }
            let back = directed.get(&(b, a)).copied().unwrap_or(0);
            if back != 1 {
                return Err(MeshError::NotClosed(a.min(b), a.max(b), n + back));
            }
        }
        let v = self.signed_volume();
        if v.is_nan() || v <= 0.0 {
            return Err(MeshError::NoVolume(v));
        }
        Ok(())
    }

    /// Reverse every triangle (turns an inward-oriented mesh outward).
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }

    /// Flip the mesh if it encloses a negative volume.
    pub fn orient_outward(&mut self) {
        if self.signed_volume() < 0.0 {
            self.flip();
        }
    }

    /// Merge vertices closer than `eps` (files often repeat a vertex per face) and drop
    /// triangles that become degenerate.
    pub fn welded(&self, eps: f32) -> Mesh {
        let key = |p: &Point3<f32>| {
            let q = p.coords / eps;
            (q.x.round() as i64, q.y.round() as i64, q.z.round() as i64)
        };
        let mut map: HashMap<(i64, i64, i64), u32> = HashMap::new();
        let mut vertices = Vec::new();
        let remap: Vec<u32> = self
            .vertices
            .iter()
            .map(|p| {
                *map.entry(key(p)).or_insert_with(|| {
                    vertices.push(*p);
                    (vertices.len() - 1) as u32
                })
            })
            .collect();
        let triangles = self
            .triangles
            .iter()
            .map(|t| t.map(|i| remap[i as usize]))
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        Mesh {
            vertices,
            triangles,
        }
    }

    /// The mesh moved by `iso` (applied after scaling by `scale`).
    pub fn transformed(&self, iso: &Isometry3<f64>, scale: f64) -> Mesh {
        Mesh {
            vertices: self
                .vertices
                .iter()
                .map(|v| (iso * Point3::from(v.coords.cast::<f64>() * scale)).cast::<f32>())
                .collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Append another mesh's triangles.
    pub fn append(&mut self, other: &Mesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + off)));
    }

    /// A parry3d triangle mesh with a BVH. `oriented` adds the pseudo-normals that
    /// make `contains_point` answer for the solid.
    pub fn to_parry(&self, oriented: bool) -> Result<TriMesh, MeshError> {
        self.check_indices()?;
        let verts: Vec<PVec> = self
            .vertices
            .iter()
            .map(|v| PVec::new(v.x, v.y, v.z))
            .collect();
        let flags = if oriented {
            TriMeshFlags::ORIENTED
        } else {
            TriMeshFlags::empty()
        };
        TriMesh::with_flags(verts, self.triangles.clone(), flags)
            .map_err(|e| MeshError::Collision(e.to_string()))
    }
}

/// An object: closed parts whose union is the solid, and the parry structures to
/// query it. Built once per object, shared by the camera, the samplers and the labels.
pub struct ObjectMesh {
    /// All parts concatenated, for rendering and for the simulator.
    pub mesh: Mesh,
    pub parts: Vec<Mesh>,
    whole: TriMesh,
    part_shapes: Vec<TriMesh>,
}

/// A ray hit on an object's surface.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub distance: f32,
    pub point: Point3<f32>,
    /// Outward unit normal of the hit triangle.
    pub normal: Vector3<f32>,
    /// Index of the hit triangle in [`ObjectMesh::mesh`].
    pub triangle: usize,
}

impl ObjectMesh {
    /// From closed parts; each must be watertight and outward oriented.
    pub fn from_parts(parts: Vec<Mesh>) -> Result<Self, MeshError> {
        if parts.is_empty() {
            return Err(MeshError::Empty);
        }
        let mut mesh = Mesh::default();
        for p in &parts {
            p.check_indices()?;
            mesh.append(p);
        }
        let part_shapes = if parts.len() > 1 {
            parts
                .iter()
                .map(|p| p.to_parry(true))
                .collect::<Result<Vec<_>, _>>()?
        } else {
            Vec::new()
        };
        let whole = mesh.to_parry(parts.len() == 1)?;
        Ok(Self {
            mesh,
            parts,
            whole,
            part_shapes,
        })
    }

    /// A single-part object from any mesh, without requiring it to be closed (file
    /// meshes are used as they are; [`Mesh::check_closed_oriented`] says whether they are).
    pub fn single(mesh: Mesh) -> Result<Self, MeshError> {
        Self::from_parts(vec![mesh])
    }

    pub fn trimesh(&self) -> &TriMesh {
        &self.whole
    }

    /// First surface hit along a ray (`dir` unit), within `max_dist`.
    pub fn cast(&self, origin: &Point3<f32>, dir: &Vector3<f32>, max_dist: f32) -> Option<Hit> {
        let ray = Ray::new(
            PVec::new(origin.x, origin.y, origin.z),
            PVec::new(dir.x, dir.y, dir.z),
        );
        let hit = self
            .whole
            .cast_local_ray_and_get_normal(&ray, max_dist, false)?;
        let point = origin + dir * hit.time_of_impact;
        let n = Vector3::new(hit.normal.x, hit.normal.y, hit.normal.z);
        // Ray casts on a non-solid trimesh report the normal facing the ray; use the
        // triangle's own (outward) normal instead.
        let normal = self.triangle_normal(hit.subshape as usize).unwrap_or(n);
        Some(Hit {
            distance: hit.time_of_impact,
            point,
            normal,
            triangle: hit.subshape as usize,
        })
    }

    /// Outward unit normal of triangle `t` of [`Self::mesh`].
    pub fn triangle_normal(&self, t: usize) -> Option<Vector3<f32>> {
        let t = self.mesh.triangles.get(t)?;
        let [a, b, c] = t.map(|i| self.mesh.vertices[i as usize]);
        (b - a).cross(&(c - a)).try_normalize(1e-20)
    }

    /// Whether a point is inside the solid (the union of the parts).
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        let q = PVec::new(p.x, p.y, p.z);
        if self.part_shapes.is_empty() {
            self.whole.contains_local_point(q)
        } else {
            self.part_shapes.iter().any(|s| s.contains_local_point(q))
        }
    }

    /// Whether a point lies inside a part other than `except` (a surface point of one
    /// part buried in another is not on the object's surface).
    pub fn inside_other_part(&self, p: &Point3<f32>, except: Option<usize>) -> bool {
        let q = PVec::new(p.x, p.y, p.z);
        self.part_shapes
            .iter()
            .enumerate()
            .any(|(i, s)| Some(i) != except && s.contains_local_point(q))
    }

    /// Which part a triangle of [`Self::mesh`] belongs to.
    pub fn part_of_triangle(&self, t: usize) -> usize {
        let mut end = 0;
        for (i, p) in self.parts.iter().enumerate() {
            end += p.triangles.len();
            if t < end {
                return i;
            }
        }
        self.parts.len() - 1
    }

    pub fn part_count(&self) -> usize {
        self.parts.len()
    }

    /// Centre of the axis-aligned bounds and the radius of the bounding sphere about it.
    pub fn bounding_sphere(&self) -> (Point3<f32>, f32) {
        let (lo, hi) = self.mesh.bounds();
        let c = nalgebra::center(&lo, &hi);
        let r = self
            .mesh
            .vertices
            .iter()
            .map(|v| (v - c).norm())
            .fold(0.0f32, f32::max);
        (c, r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
        ];
        Mesh::new(v, vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]).unwrap()
    }

    #[test]
    fn closed_oriented_checks() {
        let m = tetra();
        m.check_closed_oriented().unwrap();
        assert!((m.signed_volume() - 1.0 / 6.0).abs() < 1e-9);
        let mut f = m.clone();
        f.flip();
        assert!(matches!(
            f.check_closed_oriented(),
            Err(MeshError::NoVolume(_))
        ));
        let mut open = m.clone();
        open.triangles.pop();
        assert!(matches!(
            open.check_closed_oriented(),
            Err(MeshError::NotClosed(..))
        ));
        let mut bad = m.clone();
        bad.triangles[0] = [0, 1, 2];
        assert!(bad.check_closed_oriented().is_err());
        assert!(matches!(
            Mesh::new(m.vertices.clone(), vec![[0, 1, 9]]),
            Err(MeshError::IndexOutOfRange { .. })
        ));
    }

    #[test]
    fn weld_merges_duplicates() {
        let m = tetra();
        let mut soup = Mesh::default();
        for t in &m.triangles {
            let base = soup.vertices.len() as u32;
            soup.vertices
                .extend(t.iter().map(|&i| m.vertices[i as usize]));
            soup.triangles.push([base, base + 1, base + 2]);
        }
        assert!(soup.check_closed_oriented().is_err());
        let w = soup.welded(1e-6);
        assert_eq!(w.vertices.len(), 4);
        w.check_closed_oriented().unwrap();
    }

    #[test]
    fn ray_hits_report_outward_normals() {
        let o = ObjectMesh::single(tetra()).unwrap();
        let hit = o
            .cast(&Point3::new(0.2, 0.2, -1.0), &Vector3::z(), 10.0)
            .expect("hits the bottom face");
        assert!((hit.distance - 1.0).abs() < 1e-5);
        assert!((hit.normal - -Vector3::z()).norm() < 1e-5);
        // From inside, the exit face normal still points outward.
        let hit = o
            .cast(&Point3::new(0.1, 0.1, 0.1), &-Vector3::z(), 10.0)
            .unwrap();
        assert!((hit.normal - -Vector3::z()).norm() < 1e-5);
        assert!(o.contains(&Point3::new(0.1, 0.1, 0.1)));
        assert!(!o.contains(&Point3::new(1.0, 1.0, 1.0)));
    }
}
