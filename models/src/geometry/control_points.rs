//! The coarse gripper point cloud h(g) of the paper's Eq. 4.

use nalgebra::Point3;

use super::grasp::Grasp;

/// The 6 x 3 control points of the Franka Panda in the gripper frame, in the order of the
/// 6-DoF GraspNet code: two points at the origin, then the two finger bases, then the
/// two fingertips (+x finger first).
pub const PANDA_CONTROL_POINTS: [[f64; 3]; 6] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0527, 0.0, 0.0753],
    [-0.0527, 0.0, 0.0753],
    [0.0527, 0.0, 0.1053],
    [-0.0527, 0.0, 0.1053],
];

/// h(g): `local` control points (a gripper's, in its own frame) placed at grasp `g`.
pub fn control_points(g: &Grasp, local: &[[f64; 3]; 6]) -> [Point3<f64>; 6] {
    local.map(|p| g.transform_point(&Point3::from(p)))
}

/// h(g) with the fingers swapped: the same grasp seen with the other finger first.
/// Loss functions take the minimum over both orders.
pub fn symmetric_control_points(g: &Grasp, local: &[[f64; 3]; 6]) -> [Point3<f64>; 6] {
    let mut swapped = *local;
    swapped.swap(2, 3);
    swapped.swap(4, 5);
    control_points(g, &swapped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn identity_grasp_gives_the_local_points() {
        let pts = control_points(&Grasp::identity(), &PANDA_CONTROL_POINTS);
        for (p, q) in pts.iter().zip(PANDA_CONTROL_POINTS.iter()) {
            assert!((p.coords - Vector3::from(*q)).norm() < 1e-15);
        }
        let sym = symmetric_control_points(&Grasp::identity(), &PANDA_CONTROL_POINTS);
        assert!((sym[2].x + 0.0527).abs() < 1e-15);
        // Swapping fingers equals rotating by pi about the approach axis.
        let rot = control_points(&Grasp::identity().finger_swapped(), &PANDA_CONTROL_POINTS);
        for (a, b) in sym.iter().zip(rot.iter()) {
            assert!((a - b).norm() < 1e-12);
        }
    }
}
