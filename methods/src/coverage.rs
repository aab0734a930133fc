//! Coverage of ground-truth grasps by generated ones, and the kept ratio.

use capgrasp_models::{Cone, Grasp};
use serde::{Deserialize, Serialize};

/// A ground-truth grasp is covered by a generated grasp when their approach vectors
/// differ by less than `max_angle_deg` and their positions (gripper-frame origins) by
/// less than `max_distance_m`. Defaults are the paper's 10 degrees and 2 cm.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoverageRule {
    pub max_angle_deg: f64,
    pub max_distance_m: f64,
}

impl Default for CoverageRule {
    fn default() -> Self {
        Self {
            max_angle_deg: 10.0,
            max_distance_m: 0.02,
        }
    }
}

impl CoverageRule {
    pub fn covers(&self, generated: &Grasp, ground_truth: &Grasp) -> bool {
        let cos_limit = self.max_angle_deg.to_radians().cos();
        (generated.position - ground_truth.position).norm() < self.max_distance_m
            && generated.approach().dot(&ground_truth.approach()) > cos_limit
    }

    /// For each generated grasp, the indices of the ground-truth grasps it covers.
    pub fn cover_lists(&self, generated: &[Grasp], ground_truth: &[Grasp]) -> Vec<Vec<usize>> {
        generated
            .iter()
            .map(|g| {
                ground_truth
                    .iter()
                    .enumerate()
                    .filter(|(_, t)| self.covers(g, t))
                    .map(|(i, _)| i)
                    .collect()
            })
            .collect()
    }
}

/// Fraction of `grasps` whose approach lies in `cone`; `None` for an empty set.
pub fn kept_ratio(grasps: &[Grasp], cone: &Cone) -> Option<f64> {
    if grasps.is_empty() {
        return None;
    }
    let kept = grasps
        .iter()
        .filter(|g| cone.contains(&g.approach()))
        .count();
    Some(kept as f64 / grasps.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn grasp(axis_angle_deg: f64, p: [f64; 3]) -> Grasp {
        // Rotation about x tilts the approach (+z) by the given angle.
        let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), axis_angle_deg.to_radians());
        Grasp::new(q, Vector3::from(p))
    }

    #[test]
    fn coverage_needs_both_angle_and_distance() {
        let rule = CoverageRule::default();
        let gt = grasp(0.0, [0.0, 0.0, 0.0]);
        assert!(rule.covers(&grasp(9.0, [0.019, 0.0, 0.0]), &gt));
        assert!(!rule.covers(&grasp(11.0, [0.0, 0.0, 0.0]), &gt));
        assert!(!rule.covers(&grasp(0.0, [0.0, 0.021, 0.0]), &gt));
    }

    #[test]
    fn kept_ratio_counts_in_cone_approaches() {
        let cone = Cone::from_degrees(Vector3::z(), 30.0).unwrap();
        let gs = [
            grasp(10.0, [0.0; 3]),
            grasp(29.0, [0.0; 3]),
            grasp(31.0, [0.0; 3]),
            grasp(170.0, [0.0; 3]),
        ];
        assert_eq!(kept_ratio(&gs, &cone), Some(0.5));
        assert_eq!(kept_ratio(&[], &cone), None);
    }
}
