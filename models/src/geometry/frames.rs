//! Frame conventions and conversions.
//!
//! - **Scan frame**: whatever frame a file was uploaded in; kept as is.
//! - **Camera frame** of rendered views: OpenGL style, x right, y up, the camera looks
//!   along -z. So -y is "top-down" in a view, as in the public CAPGrasp code.
//! - **World frame**: z up (ROS, most robot setups).
//! - **Approach space**: defined only by Eq. 2-3 ([`super::ApproachSpace`]).
//!
//! The y-up <-> z-up change used here is a rotation by -pi/2 about x for y-up to z-up:
//! (x, y, z)_yup = (x, z_w, -y_w), i.e. world +z (up) is +y in the y-up frame.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::{error::GeometryError, grasp::Grasp};

/// Rotation taking z-up world coordinates to the y-up (OpenGL camera style) frame.
pub fn zup_to_yup() -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
}

pub fn yup_to_zup() -> Rotation3<f64> {
    zup_to_yup().inverse()
}

/// ROS / Eigen-style scalar-last quaternion `[x, y, z, w]`.
pub fn to_ros_xyzw(g: &Grasp) -> [f64; 4] {
    let [w, x, y, z] = g.wxyz();
    [x, y, z, w]
}

pub fn from_ros_xyzw(q: [f64; 4], p: [f64; 3]) -> Result<Grasp, GeometryError> {
    Grasp::from_wxyz([q[3], q[0], q[1], q[2]], p)
}

/// Rotate a grasp into another frame about the origin.
pub fn rotate_grasp(r: &Rotation3<f64>, g: &Grasp) -> Grasp {
    let q = UnitQuaternion::from_rotation_matrix(r);
    Grasp::new(q * g.rotation, r * g.position)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_up_is_camera_up() {
        let up = zup_to_yup() * Vector3::z();
        assert!((up - Vector3::y()).norm() < 1e-12);
        let back = yup_to_zup() * Vector3::y();
        assert!((back - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn ros_round_trip() {
        let g = Grasp::from_wxyz([0.7, 0.1, 0.7, -0.1], [1.0, 2.0, 3.0]).unwrap();
        let back = from_ros_xyzw(to_ros_xyzw(&g), g.position_array()).unwrap();
        assert!(back.rotation.angle_to(&g.rotation) < 1e-12);
    }
}
