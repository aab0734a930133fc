//! The approach-space transform T_vA of the paper's Eq. 2-3.
//!
//! R_vA is the unique rotation in the plane spanned by v_A and -y that takes v_A onto -y
//! (Rodrigues' formula about the axis v_A x (-y), by the angle between them).
//! The paper writes the axis as v_A x y with its sign folded into the angle; the rotation
//! is the same. Two cases need care:
//! - v_A = -y: the identity, exactly.
//! - v_A = +y: the plane is not unique. We use the documented fixed choice of a rotation
//!   by pi about +x, which maps +y to -y and +z to -z.

use nalgebra::{Isometry3, Point3, Rotation3, Unit, Vector3};

use super::{cone::Cone, grasp::Grasp};

/// Below this |v_A x -y| (with v_A near +y), the fixed choice is used.
const ANTIPARALLEL_EPS: f64 = 1e-12;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApproachSpace {
    rotation: Rotation3<f64>,
}

impl ApproachSpace {
    /// The approach space of cone axis `v_a` (any non-zero vector; normalised here).
    pub fn new(v_a: &Unit<Vector3<f64>>) -> Self {
        let target = -Vector3::y();
        let v = v_a.into_inner();
        let cross = v.cross(&target);
        let sin = cross.norm();
        let cos = v.dot(&target);
        let rotation = if sin < ANTIPARALLEL_EPS {
            if cos > 0.0 {
                Rotation3::identity()
            } else {
                Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            }
        } else {
            Rotation3::from_axis_angle(&Unit::new_unchecked(cross / sin), sin.atan2(cos))
        };
        Self { rotation }
    }

    pub fn for_cone(cone: &Cone) -> Self {
        Self::new(&cone.axis())
    }

    /// R_vA: camera (or scan) frame to approach space.
    pub fn rotation(&self) -> &Rotation3<f64> {
        &self.rotation
    }

    /// T_vA as an isometry (no translation: the cloud is centred separately).
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Default::default(), self.rotation.into())
    }

    pub fn grasp_to_approach(&self, g: &Grasp) -> Grasp {
        g.transformed_by(&self.isometry())
    }

    pub fn grasp_from_approach(&self, g: &Grasp) -> Grasp {
        g.transformed_by(&self.isometry().inverse())
    }

    pub fn vector_to_approach(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    pub fn vector_from_approach(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse() * v
    }

    /// Rotate a point cloud into the approach space in place.
    pub fn points_to_approach(&self, points: &mut [Point3<f32>]) {
        rotate_points(&self.rotation, points);
    }

    pub fn points_from_approach(&self, points: &mut [Point3<f32>]) {
        rotate_points(&self.rotation.inverse(), points);
    }
}

fn rotate_points(r: &Rotation3<f64>, points: &mut [Point3<f32>]) {
    let m = r.matrix().cast::<f32>();
    for p in points {
        *p = Point3::from(m * p.coords);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_at_minus_y_and_defined_at_plus_y() {
        let s = ApproachSpace::new(&-Vector3::y_axis());
        assert_eq!(*s.rotation(), Rotation3::identity());
        let s = ApproachSpace::new(&Vector3::y_axis());
        let m = s.rotation().matrix();
        assert!(m.iter().all(|v| v.is_finite()));
        assert!((s.vector_to_approach(&Vector3::y()) + Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn stays_in_the_plane() {
        let v = Unit::new_normalize(Vector3::new(0.3, 0.2, -0.9));
        let s = ApproachSpace::new(&v);
        let normal = v.cross(&-Vector3::y()).normalize();
        // The rotation axis is the plane's normal, so the normal is fixed.
        assert!((s.vector_to_approach(&normal) - normal).norm() < 1e-12);
    }
}
