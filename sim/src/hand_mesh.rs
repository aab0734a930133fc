//! The open Franka Panda gripper as ACRONYM models it: its collision mesh
//! (`franka_gripper_collision_mesh.stl`, shipped in `models/data/grippers/`, MIT) is
//! three convex pieces, the palm and two fingers. Their bounding boxes are the
//! `Gripper` boxes; the pieces themselves are what ACRONYM's grasps were checked
//! against: the palm has rounded sides, and each finger narrows towards its tip (the
//! outer face recedes from x 0.066 to 0.054, the tip is chamfered), so a box finger
//! collides with rims and handles that the real one clears.

use std::sync::OnceLock;

use capgrasp_models::Gripper;
use capgrasp_models::gripper::BoxShape;
use parry3d::math::Vector;

/// The STL bytes, compiled in: the product needs no data folder at run time.
const FRANKA_COLLISION_STL: &[u8] =
    include_bytes!("../../models/data/grippers/franka_panda/franka_gripper_collision_mesh.stl");

/// Vertices of the palm, the +x finger and the -x finger (gripper frame, metres).
#[derive(Clone, Debug)]
pub struct HandPieces {
    pub palm: Vec<Vector>,
    pub finger_plus: Vec<Vector>,
    pub finger_minus: Vec<Vector>,
}

fn find(parent: &mut [usize], mut a: usize) -> usize {
    while parent[a] != a {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    a
}

/// Splits the mesh into connected components and names them (lowest is the palm,
/// the others by the sign of x). `None` if the mesh is not three pieces.
fn split(stl: &[u8]) -> Option<HandPieces> {
    let mesh = stl_io::read_stl(&mut std::io::Cursor::new(stl)).ok()?;
    let n = mesh.vertices.len();
    let mut parent: Vec<usize> = (0..n).collect();
    for f in &mesh.faces {
        for k in 1..3 {
            let (a, b) = (
                find(&mut parent, f.vertices[0]),
                find(&mut parent, f.vertices[k]),
            );
            parent[a] = b;
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<Vector>> = Default::default();
    for (i, v) in mesh.vertices.iter().enumerate() {
        let root = find(&mut parent, i);
        groups
            .entry(root)
            .or_default()
            .push(Vector::new(v.0[0], v.0[1], v.0[2]));
    }
    if groups.len() != 3 {
        return None;
    }
    let mean = |g: &[Vector]| g.iter().copied().sum::<Vector>() / g.len() as f32;
    let mut parts: Vec<Vec<Vector>> = groups.into_values().collect();
    parts.sort_by(|a, b| mean(a).z.total_cmp(&mean(b).z));
    let palm = parts.remove(0);
    parts.sort_by(|a, b| mean(b).x.total_cmp(&mean(a).x));
    let finger_minus = parts.pop()?;
    let finger_plus = parts.pop()?;
    Some(HandPieces {
        palm,
        finger_plus,
        finger_minus,
    })
}

fn franka() -> Option<&'static HandPieces> {
    static PIECES: OnceLock<Option<HandPieces>> = OnceLock::new();
    PIECES.get_or_init(|| split(FRANKA_COLLISION_STL)).as_ref()
}

/// Whether the points' bounds match the box within `tol` (m) on every side.
fn fits(points: &[Vector], b: &BoxShape, tol: f32) -> bool {
    let lo = points
        .iter()
        .copied()
        .fold(Vector::splat(f32::MAX), Vector::min);
    let hi = points
        .iter()
        .copied()
        .fold(Vector::splat(f32::MIN), Vector::max);
    (0..3).all(|k| {
        let (c, h) = (b.center[k] as f32, b.half_extents[k] as f32);
        (lo[k] - (c - h)).abs() < tol && (hi[k] - (c + h)).abs() < tol
    })
}

/// The collision-mesh pieces of the open gripper, if `gripper` is the Franka Panda
/// whose boxes are those pieces' bounds (another gripper, or a Panda with edited
/// boxes, keeps its boxes).
pub fn pieces_for(gripper: &Gripper) -> Option<&'static HandPieces> {
    let p = franka()?;
    let open = gripper.max_opening;
    let tol = 0.005;
    (fits(&p.palm, &gripper.palm, tol)
        && fits(&p.finger_plus, &gripper.finger_box(1.0, open), tol)
        && fits(&p.finger_minus, &gripper.finger_box(-1.0, open), tol))
    .then_some(p)
}

/// A convex piece as half-spaces, for exact tests against triangles (separating axes).
/// parry's `ConvexPolyhedron` point and GJK queries reported points 2-3 mm outside
/// this finger's hull as inside, so the tests are done here.
#[derive(Clone, Debug)]
pub struct ConvexPiece {
    /// Outward unit normals and offsets: inside is `n . p <= d` for every plane.
    planes: Vec<(Vector, f32)>,
    vertices: Vec<Vector>,
    /// Unit directions of the hull's edges (deduplicated).
    edges: Vec<Vector>,
}

impl ConvexPiece {
    /// The convex hull of `points`; `None` if they span no volume.
    pub fn hull(points: &[Vector]) -> Option<Self> {
        if points.len() < 4 {
            return None;
        }
        let (vertices, triangles) = parry3d::transformation::convex_hull(points);
        if triangles.len() < 4 {
            return None;
        }
        let centroid = vertices.iter().copied().sum::<Vector>() / vertices.len() as f32;
        let mut planes: Vec<(Vector, f32)> = Vec::new();
        let mut edges: Vec<Vector> = Vec::new();
        for t in &triangles {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            let mut n = (b - a).cross(c - a);
            if n.length() < 1e-12 {
                continue;
            }
            n = n.normalize();
            // Orient outward whatever the winding.
            if n.dot(centroid - a) > 0.0 {
                n = -n;
            }
            if !planes.iter().any(|(m, _)| m.dot(n) > 0.99999) {
                planes.push((n, n.dot(a)));
            }
            for e in [b - a, c - b, a - c] {
                let e = e.normalize_or_zero();
                if e != Vector::ZERO && !edges.iter().any(|f| f.dot(e).abs() > 0.99999) {
                    edges.push(e);
                }
            }
        }
        // Each plane's offset is the hull's extent along it (a vertex may sit a hair
        // beyond a merged near-coplanar face).
        for (n, d) in &mut planes {
            *d = vertices.iter().map(|v| n.dot(*v)).fold(*d, f32::max);
        }
        (planes.len() >= 4).then_some(Self {
            planes,
            vertices,
            edges,
        })
    }

    pub fn contains(&self, p: Vector) -> bool {
        self.planes.iter().all(|(n, d)| n.dot(p) <= *d)
    }

    fn extent(&self, axis: Vector) -> (f32, f32) {
        self.vertices
            .iter()
            .map(|v| axis.dot(*v))
            .fold((f32::MAX, f32::MIN), |(lo, hi), x| (lo.min(x), hi.max(x)))
    }

    /// Whether the triangle touches the piece (separating-axis test).
    pub fn intersects_triangle(&self, a: Vector, b: Vector, c: Vector) -> bool {
        let separated = |axis: Vector, lo: f32, hi: f32| {
            let (p, q, r) = (axis.dot(a), axis.dot(b), axis.dot(c));
            p.min(q).min(r) > hi || p.max(q).max(r) < lo
        };
        if self.planes.iter().any(|(n, d)| separated(*n, f32::MIN, *d)) {
            return false;
        }
        let normal = (b - a).cross(c - a);
        if normal.length() > 1e-12 {
            let (lo, hi) = self.extent(normal);
            if separated(normal, lo, hi) {
                return false;
            }
        }
        for e in &self.edges {
            for f in [b - a, c - b, a - c] {
                let axis = e.cross(f);
                if axis.length() < 1e-9 {
                    continue;
                }
                let (lo, hi) = self.extent(axis);
                if separated(axis, lo, hi) {
                    return false;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_franka_mesh_is_three_pieces_inside_the_gripper_boxes() {
        let g = Gripper::franka_panda();
        let p = pieces_for(&g).expect("the shipped Panda matches its collision mesh");
        assert!(p.palm.len() > 50 && p.finger_plus.len() >= 8 && p.finger_minus.len() >= 8);
        assert!(p.finger_plus.iter().all(|v| v.x > 0.035));
        assert!(p.finger_minus.iter().all(|v| v.x < -0.035));
        // The finger narrows towards its tip: near the tip its outer face is well inside
        // the box's outer face (x = 0.066).
        let tip_outer = p
            .finger_plus
            .iter()
            .filter(|v| v.z > 0.105)
            .map(|v| v.x)
            .fold(f32::MIN, f32::max);
        assert!(tip_outer < 0.058, "{tip_outer}");
        // The convex piece agrees: a point 2 mm outside the tip is outside.
        let piece = ConvexPiece::hull(&p.finger_plus).unwrap();
        assert!(!piece.contains(Vector::new(0.058, 0.0, 0.108)));
        assert!(piece.contains(Vector::new(0.05, 0.0, 0.1)));
        assert!(piece.contains(Vector::new(0.06, 0.0, 0.07)));
        let tri = |x: f32| {
            (
                Vector::new(x, -0.002, 0.106),
                Vector::new(x, 0.002, 0.106),
                Vector::new(x, 0.0, 0.111),
            )
        };
        let (a, b, c) = tri(0.058);
        assert!(!piece.intersects_triangle(a, b, c));
        let (a, b, c) = tri(0.052);
        assert!(piece.intersects_triangle(a, b, c));
        let mut other = g.clone();
        other.palm.half_extents[0] = 0.2;
        assert!(pieces_for(&other).is_none());
        assert!(split(b"not an stl").is_none());
    }
}
