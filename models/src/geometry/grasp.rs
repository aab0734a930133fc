use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point3, Quaternion, Rotation3, Translation3, Unit, UnitQuaternion,
    Vector3,
};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::error::{GeometryError, check_finite};

/// A 6-DoF parallel-jaw grasp: the gripper frame's orientation and origin in some frame.
///
/// Serialises as `{"q": [w, x, y, z], "p": [x, y, z]}`, the format of the CLI and REST API.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp {
    pub rotation: UnitQuaternion<f64>,
    /// Gripper-frame origin (hand base), metres.
    pub position: Vector3<f64>,
}

impl Grasp {
    pub fn new(rotation: UnitQuaternion<f64>, position: Vector3<f64>) -> Self {
        Self { rotation, position }
    }

    pub fn identity() -> Self {
        Self::new(UnitQuaternion::identity(), Vector3::zeros())
    }

    /// From a scalar-first quaternion (normalised here) and a position.
    pub fn from_wxyz(q: [f64; 4], p: [f64; 3]) -> Result<Self, GeometryError> {
        check_finite("grasp quaternion", &q)?;
        check_finite("grasp position", &p)?;
        let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
        if quat.norm() < 1e-9 {
            return Err(GeometryError::ZeroVector {
                what: "grasp quaternion",
            });
        }
        Ok(Self::new(
            UnitQuaternion::from_quaternion(quat),
            Vector3::from(p),
        ))
    }

    /// Scalar-first quaternion with a non-negative scalar part (q and -q are the same rotation).
    pub fn wxyz(&self) -> [f64; 4] {
        let q = self.rotation.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        [s * q.w, s * q.i, s * q.j, s * q.k]
    }

    pub fn position_array(&self) -> [f64; 3] {
        [self.position.x, self.position.y, self.position.z]
    }

    /// From a homogeneous 4x4 pose. The rotation block must be orthonormal with det +1
    /// to 1e-3; it is then re-orthonormalised exactly.
    pub fn from_matrix(m: &Matrix4<f64>) -> Result<Self, GeometryError> {
        check_finite("grasp matrix", m.as_slice())?;
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > 1e-3 || r.determinant() < 0.0 {
            return Err(GeometryError::NotRigid {
                what: "grasp matrix",
                detail: format!(
                    "rotation block deviates from orthonormal by {err:.2e} (det {:.3})",
                    r.determinant()
                ),
            });
        }
        let rot = Rotation3::from_matrix_eps(&r, 1e-12, 100, Rotation3::identity());
        let p = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        Ok(Self::new(UnitQuaternion::from_rotation_matrix(&rot), p))
    }

    pub fn to_matrix(&self) -> Matrix4<f64> {
        self.isometry().to_homogeneous()
    }

    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position), self.rotation)
    }

    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self::new(iso.rotation, iso.translation.vector)
    }

    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        self.rotation.to_rotation_matrix().into_inner()
    }

    /// Unit approach vector: the gripper's +z axis, R[:, 2].
    pub fn approach(&self) -> Unit<Vector3<f64>> {
        Unit::new_unchecked(self.rotation * Vector3::z())
    }

    /// Unit closing axis: the gripper's +x axis, along which the fingers open, R[:, 0].
    pub fn closing_axis(&self) -> Unit<Vector3<f64>> {
        Unit::new_unchecked(self.rotation * Vector3::x())
    }

    /// A point given in the gripper frame, expressed in the grasp's frame.
    pub fn transform_point(&self, local: &Point3<f64>) -> Point3<f64> {
        self.rotation * local + self.position
    }

    /// This grasp seen from another frame: `iso * self`.
    pub fn transformed_by(&self, iso: &Isometry3<f64>) -> Self {
        Self::from_isometry(&(iso * self.isometry()))
    }

    /// The same physical grasp with the fingers swapped (rotated by pi about the approach).
    pub fn finger_swapped(&self) -> Self {
        let flip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        Self::new(self.rotation * flip, self.position)
    }

    pub fn is_finite(&self) -> bool {
        self.rotation
            .coords
            .iter()
            .chain(self.position.iter())
            .all(|v| v.is_finite())
    }
}

#[derive(Serialize, Deserialize)]
struct GraspRepr {
    q: [f64; 4],
    p: [f64; 3],
}

impl Serialize for Grasp {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        GraspRepr {
            q: self.wxyz(),
            p: self.position_array(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Grasp {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = GraspRepr::deserialize(d)?;
        Grasp::from_wxyz(r.q, r.p).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_and_rejects_zero_quaternion() {
        let g = Grasp::from_wxyz([0.5, 0.5, 0.5, 0.5], [0.1, 0.2, 0.3]).unwrap();
        let s = serde_json::to_string(&g).unwrap();
        let back: Grasp = serde_json::from_str(&s).unwrap();
        assert!((back.position - g.position).norm() < 1e-12);
        assert!(back.rotation.angle_to(&g.rotation) < 1e-12);
        assert!(serde_json::from_str::<Grasp>(r#"{"q":[0,0,0,0],"p":[0,0,0]}"#).is_err());
        assert!(Grasp::from_wxyz([f64::NAN, 0.0, 0.0, 1.0], [0.0; 3]).is_err());
    }

    #[test]
    fn matrix_round_trip_and_rejects_reflection() {
        let g = Grasp::from_wxyz([0.9, 0.1, -0.3, 0.2], [0.0, -0.1, 0.4]).unwrap();
        let back = Grasp::from_matrix(&g.to_matrix()).unwrap();
        assert!(back.rotation.angle_to(&g.rotation) < 1e-9);
        let mut m = Matrix4::identity();
        m[(0, 0)] = -1.0;
        assert!(Grasp::from_matrix(&m).is_err());
    }

    #[test]
    fn approach_is_third_column() {
        let g = Grasp::from_wxyz([0.9, 0.1, -0.3, 0.2], [0.0; 3]).unwrap();
        let r = g.rotation_matrix();
        assert!((g.approach().into_inner() - r.column(2)).norm() < 1e-12);
        assert!((g.closing_axis().into_inner() - r.column(0)).norm() < 1e-12);
    }
}
