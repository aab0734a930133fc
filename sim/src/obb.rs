//! Oriented box against a triangle mesh: BVH traversal with separating-axis tests.
//!
//! parry's generic box-vs-trimesh test culls with the box's world AABB, which for a
//! rotated 20 cm palm covers a whole small object, then runs GJK per triangle; this
//! culls nodes against the oriented box and tests triangles with the 13 SAT axes.

use parry3d::math::{Pose, Vector};
use parry3d::partitioning::TraversalAction;
use parry3d::shape::TriMesh;

/// Whether the box (`half` extents, placed at `pose` in the mesh frame) touches any
/// triangle of `mesh`. Surfaces only: containment is tested separately.
pub fn box_hits_trimesh(mesh: &TriMesh, pose: &Pose, half: Vector) -> bool {
    box_hits_trimesh_with(mesh, pose, half, |_, _, _| true)
}

/// [`box_hits_trimesh`] with an exact test of a shape inside the box: `narrow` gets each
/// triangle that touches the box, in the box frame, and says whether the shape touches it.
pub fn box_hits_trimesh_with(
    mesh: &TriMesh,
    pose: &Pose,
    half: Vector,
    mut narrow: impl FnMut(Vector, Vector, Vector) -> bool,
) -> bool {
    traverse(mesh, pose, half, true, &mut narrow)
}

/// Visits the triangles in BVH leaves that overlap the box (no exact triangle test: for
/// callers that test the triangles themselves), in the box frame, until `visit` says stop.
pub fn triangles_near_box(
    mesh: &TriMesh,
    pose: &Pose,
    half: Vector,
    mut visit: impl FnMut(Vector, Vector, Vector) -> bool,
) {
    traverse(mesh, pose, half, false, &mut visit);
}

fn traverse(
    mesh: &TriMesh,
    pose: &Pose,
    half: Vector,
    exact: bool,
    narrow: &mut dyn FnMut(Vector, Vector, Vector) -> bool,
) -> bool {
    let c = pose.translation;
    let axes = [
        pose.rotation * Vector::X,
        pose.rotation * Vector::Y,
        pose.rotation * Vector::Z,
    ];
    // Box extent along each world axis.
    let world_radius = Vector::new(
        half.x * axes[0].x.abs() + half.y * axes[1].x.abs() + half.z * axes[2].x.abs(),
        half.x * axes[0].y.abs() + half.y * axes[1].y.abs() + half.z * axes[2].y.abs(),
        half.x * axes[0].z.abs() + half.y * axes[1].z.abs() + half.z * axes[2].z.abs(),
    );
    let mut hit = false;
    mesh.bvh().traverse(|node| {
        let (lo, hi) = (node.mins(), node.maxs());
        let nc = (lo + hi) * 0.5;
        let nh = (hi - lo) * 0.5;
        let d = c - nc;
        if d.abs().cmpgt(world_radius + nh).any() {
            return TraversalAction::Prune;
        }
        for (j, a) in axes.iter().enumerate() {
            let r = nh.x * a.x.abs() + nh.y * a.y.abs() + nh.z * a.z.abs();
            if d.dot(*a).abs() > half[j] + r {
                return TraversalAction::Prune;
            }
        }
        if let Some(i) = node.leaf_data() {
            let t = mesh.triangle(i);
            let local = |p: Vector| {
                Vector::new(
                    (p - c).dot(axes[0]),
                    (p - c).dot(axes[1]),
                    (p - c).dot(axes[2]),
                )
            };
            let (a, b, tc) = (local(t.a), local(t.b), local(t.c));
            if (!exact || triangle_hits_box(a, b, tc, half)) && narrow(a, b, tc) {
                hit = true;
                return TraversalAction::EarlyExit;
            }
        }
        TraversalAction::Continue
    });
    hit
}

/// Triangle against the box `[-h, h]` (Akenine-Moller's separating axes).
fn triangle_hits_box(v0: Vector, v1: Vector, v2: Vector, h: Vector) -> bool {
    let lo = v0.min(v1).min(v2);
    let hi = v0.max(v1).max(v2);
    if lo.cmpgt(h).any() || hi.cmplt(-h).any() {
        return false;
    }
    let e = [v1 - v0, v2 - v1, v0 - v2];
    let n = e[0].cross(v2 - v0);
    let r = h.x * n.x.abs() + h.y * n.y.abs() + h.z * n.z.abs();
    if n.dot(v0).abs() > r {
        return false;
    }
    for edge in e {
        for axis in [Vector::X, Vector::Y, Vector::Z] {
            let a = edge.cross(axis);
            let (p0, p1, p2) = (a.dot(v0), a.dot(v1), a.dot(v2));
            let r = h.x * a.x.abs() + h.y * a.y.abs() + h.z * a.z.abs();
            if p0.min(p1).min(p2) > r || p0.max(p1).max(p2) < -r {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::math::Rotation;
    use parry3d::query::intersection_test;
    use parry3d::shape::Cuboid;

    /// Agrees with parry's own test on random boxes around a sphere mesh.
    #[test]
    fn agrees_with_parry() {
        let m = crate::ObjectMesh::sphere(nalgebra::Point3::origin(), 0.05, 12, 16).unwrap();
        let mut disagreements = 0;
        for i in 0..500 {
            let f = i as f32;
            let pose = Pose::from_parts(
                Vector::new(
                    (f * 0.37).sin() * 0.08,
                    (f * 0.61).cos() * 0.08,
                    (f * 0.23).sin() * 0.08,
                ),
                Rotation::from_scaled_axis(Vector::new(f.sin(), (f * 1.3).cos(), (f * 0.7).sin())),
            );
            let half = Vector::new(0.03, 0.01, 0.02);
            let ours = box_hits_trimesh(m.trimesh(), &pose, half);
            let theirs = intersection_test(&pose, &Cuboid::new(half), &Pose::IDENTITY, m.trimesh())
                .unwrap()
                .intersecting;
            // parry also reports boxes wholly inside the closed mesh (it tests the solid
            // for some shapes); only count cases where ours hits and parry does not.
            if ours && !theirs {
                disagreements += 1;
            }
            if !ours && theirs && !m.trimesh().bvh().is_empty() {
                use parry3d::query::PointQuery;
                if !m.trimesh().contains_local_point(pose.translation) {
                    disagreements += 1;
                }
            }
        }
        assert_eq!(disagreements, 0);
    }
}
