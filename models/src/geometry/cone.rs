use nalgebra::{Unit, Vector3};
use serde::{Deserialize, Serialize};

use super::error::{GeometryError, check_finite};

/// A spherical cone of approach directions: unit `axis` and `half_angle` in radians,
/// 0 < half_angle <= pi. Construction validates both, so a `Cone` is always usable.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Cone {
    axis: Unit<Vector3<f64>>,
    half_angle: f64,
}

/// Slack for rounding: a direction exactly on the boundary is inside.
const BOUNDARY_EPS: f64 = 1e-9;

impl Cone {
    pub fn new(axis: Vector3<f64>, half_angle_rad: f64) -> Result<Self, GeometryError> {
        check_finite("cone axis", axis.as_slice())?;
        check_finite("cone half-angle", &[half_angle_rad])?;
        let norm = axis.norm();
        if norm < 1e-12 {
            return Err(GeometryError::ZeroVector { what: "cone axis" });
        }
        if !(half_angle_rad > 0.0 && half_angle_rad <= std::f64::consts::PI + 1e-12) {
            return Err(GeometryError::HalfAngleOutOfRange {
                degrees: half_angle_rad.to_degrees(),
            });
        }
        Ok(Self {
            axis: Unit::new_unchecked(axis / norm),
            half_angle: half_angle_rad.min(std::f64::consts::PI),
        })
    }

    pub fn from_degrees(axis: Vector3<f64>, half_angle_deg: f64) -> Result<Self, GeometryError> {
        check_finite("cone half-angle", &[half_angle_deg])?;
        if !(half_angle_deg > 0.0 && half_angle_deg <= 180.0) {
            return Err(GeometryError::HalfAngleOutOfRange {
                degrees: half_angle_deg,
            });
        }
        Self::new(axis, half_angle_deg.to_radians())
    }

    pub fn axis(&self) -> Unit<Vector3<f64>> {
        self.axis
    }

    pub fn half_angle(&self) -> f64 {
        self.half_angle
    }

    pub fn half_angle_deg(&self) -> f64 {
        self.half_angle.to_degrees()
    }

    /// Angle in radians between `direction` (need not be unit) and the axis.
    /// A zero or non-finite direction has no angle: returns `f64::NAN`.
    pub fn angle_to(&self, direction: &Vector3<f64>) -> f64 {
        let n = direction.norm();
        if !(n.is_finite() && n > 0.0) {
            return f64::NAN;
        }
        // atan2 of |cross| and dot is accurate at small and large angles alike.
        let d = direction / n;
        d.cross(&self.axis).norm().atan2(d.dot(&self.axis))
    }

    /// Whether an approach direction lies inside the cone (boundary included).
    /// Zero and non-finite directions are never inside.
    pub fn contains(&self, direction: &Vector3<f64>) -> bool {
        let a = self.angle_to(direction);
        a.is_finite() && a <= self.half_angle + BOUNDARY_EPS
    }
}

#[derive(Deserialize)]
struct ConeRepr {
    axis: [f64; 3],
    half_angle_deg: f64,
}

/// Deserialises from `{"axis": [x, y, z], "half_angle_deg": 30}` with full validation.
impl<'de> Deserialize<'de> for Cone {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = ConeRepr::deserialize(d)?;
        Cone::from_degrees(Vector3::from(r.axis), r.half_angle_deg)
            .map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_input() {
        assert!(Cone::from_degrees(Vector3::zeros(), 30.0).is_err());
        assert!(Cone::from_degrees(Vector3::new(f64::NAN, 0.0, 1.0), 30.0).is_err());
        assert!(Cone::from_degrees(Vector3::z(), 0.0).is_err());
        assert!(Cone::from_degrees(Vector3::z(), -5.0).is_err());
        assert!(Cone::from_degrees(Vector3::z(), 180.5).is_err());
        assert!(Cone::from_degrees(Vector3::z(), f64::INFINITY).is_err());
        assert!(Cone::from_degrees(Vector3::z(), 180.0).is_ok());
    }

    #[test]
    fn membership() {
        let c = Cone::from_degrees(Vector3::new(0.0, -2.0, 0.0), 30.0).unwrap();
        assert!(c.contains(&Vector3::new(0.0, -1.0, 0.0)));
        assert!(c.contains(&Vector3::new(0.5f64.sqrt() * 0.0 + 0.49, -0.87, 0.0)));
        assert!(!c.contains(&Vector3::new(0.6, -0.8, 0.0)));
        assert!(!c.contains(&Vector3::zeros()));
        let full = Cone::from_degrees(Vector3::z(), 180.0).unwrap();
        assert!(full.contains(&-Vector3::z()));
    }

    #[test]
    fn json_validates() {
        let ok: Cone = serde_json::from_str(r#"{"axis":[0,0,1],"half_angle_deg":45}"#).unwrap();
        assert!((ok.half_angle_deg() - 45.0).abs() < 1e-12);
        assert!(serde_json::from_str::<Cone>(r#"{"axis":[0,0,0],"half_angle_deg":45}"#).is_err());
        assert!(serde_json::from_str::<Cone>(r#"{"axis":[0,0,1],"half_angle_deg":200}"#).is_err());
    }
}
