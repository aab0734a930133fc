//! Data-driven parallel-jaw gripper descriptions.
//!
//! A gripper is a TOML file (see `models/data/grippers/franka_panda.toml`); another
//! parallel-jaw gripper needs a new file, not new code. The Franka Panda is built in.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geometry::{Grasp, control_points};

const FRANKA_PANDA_TOML: &str = include_str!("../data/grippers/franka_panda.toml");

#[derive(Debug, Error)]
pub enum GripperError {
    #[error("cannot read gripper file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("invalid gripper description: {0}")]
    Parse(#[from] toml::de::Error),
    #[error("invalid gripper description: {0}")]
    Invalid(String),
}

/// An axis-aligned box in the gripper frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxShape {
    pub center: [f64; 3],
    pub half_extents: [f64; 3],
}

/// One finger, as a box whose inner face is the pad at x = +-opening/2.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Finger {
    /// Extent along the closing axis (x), outward from the pad.
    pub thickness: f64,
    /// Half extent along y.
    pub half_width: f64,
    pub z_min: f64,
    pub z_max: f64,
    /// The contact part of the pad along z.
    pub pad_z_min: f64,
    pub pad_z_max: f64,
}

/// Paths of display and collision meshes, relative to the gripper file's folder.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GripperMeshes {
    pub hand: Option<String>,
    pub finger: Option<String>,
    pub collision: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gripper {
    pub name: String,
    /// Distance between the pads when fully open, metres.
    pub max_opening: f64,
    /// Upper default for the grip force in simulation, newtons.
    pub max_grip_force: f64,
    /// h(g) of Eq. 4 in the gripper frame.
    pub control_points: [[f64; 3]; 6],
    pub palm: BoxShape,
    pub finger: Finger,
    #[serde(default)]
    pub meshes: GripperMeshes,
}

impl Default for Gripper {
    fn default() -> Self {
        Self::franka_panda()
    }
}

impl Gripper {
    pub fn franka_panda() -> Self {
        Self::from_toml_str(FRANKA_PANDA_TOML).expect("built-in gripper description is valid")
    }

    pub fn from_toml_str(s: &str) -> Result<Self, GripperError> {
        let g: Gripper = toml::from_str(s)?;
        g.validate()?;
        Ok(g)
    }

    pub fn from_file(path: &std::path::Path) -> Result<Self, GripperError> {
        let s = std::fs::read_to_string(path).map_err(|source| GripperError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&s)
    }

    fn validate(&self) -> Result<(), GripperError> {
        let f = &self.finger;
        let nums = [
            self.max_opening,
            self.max_grip_force,
            f.thickness,
            f.half_width,
            f.z_min,
            f.z_max,
            f.pad_z_min,
            f.pad_z_max,
        ];
        if nums.iter().any(|v| !v.is_finite()) {
            return Err(GripperError::Invalid("every number must be finite".into()));
        }
        if self.max_opening <= 0.0 || f.thickness <= 0.0 || f.half_width <= 0.0 {
            return Err(GripperError::Invalid(
                "opening, finger thickness and width must be positive".into(),
            ));
        }
        if !(f.z_min < f.z_max && f.pad_z_min < f.pad_z_max) {
            return Err(GripperError::Invalid(
                "finger z ranges must be increasing".into(),
            ));
        }
        if self
            .palm
            .half_extents
            .iter()
            .any(|v| !v.is_finite() || *v <= 0.0)
        {
            return Err(GripperError::Invalid(
                "palm half extents must be positive".into(),
            ));
        }
        Ok(())
    }

    /// The finger box for `side` (+1 or -1) at a given opening width.
    pub fn finger_box(&self, side: f64, opening: f64) -> BoxShape {
        let f = &self.finger;
        let x = side * (opening / 2.0 + f.thickness / 2.0);
        BoxShape {
            center: [x, 0.0, (f.z_min + f.z_max) / 2.0],
            half_extents: [f.thickness / 2.0, f.half_width, (f.z_max - f.z_min) / 2.0],
        }
    }

    /// The point midway between the pads' contact regions, in the gripper frame.
    pub fn grasp_center(&self) -> Point3<f64> {
        Point3::new(
            0.0,
            0.0,
            (self.finger.pad_z_min + self.finger.pad_z_max) / 2.0,
        )
    }

    /// h(g) for this gripper.
    pub fn control_points_at(&self, g: &Grasp) -> [Point3<f64>; 6] {
        control_points(g, &self.control_points)
    }

    /// Closing axis in the gripper frame.
    pub fn closing_axis(&self) -> Vector3<f64> {
        Vector3::x()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_panda_matches_the_convention() {
        let g = Gripper::franka_panda();
        assert_eq!(g.max_opening, 0.08);
        assert_eq!(g.control_points, crate::PANDA_CONTROL_POINTS);
        let left = g.finger_box(1.0, g.max_opening);
        // Inner face of the +x finger is at half the opening.
        assert!((left.center[0] - left.half_extents[0] - 0.04).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_descriptions() {
        let bad = FRANKA_PANDA_TOML.replace("max_opening = 0.08", "max_opening = -1.0");
        assert!(Gripper::from_toml_str(&bad).is_err());
        assert!(Gripper::from_toml_str("name = 3").is_err());
    }
}
