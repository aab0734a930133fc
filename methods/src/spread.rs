//! How spread out a set of grasps is: the benchmark's diversity figure. A sampler whose
//! latent space has collapsed returns one grasp many times; its coverage suffers only
//! slowly, but its spread drops to millimetres at once.

use capgrasp_models::geometry::Grasp;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use capgrasp_models::refine::grasp_centre_local;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspSpread {
    /// Root-mean-square distance of the grasp centres (between the fingers) from their
    /// mean, metres.
    pub position_m: f64,
    /// Mean angle between each approach and the normalised mean approach, degrees.
    pub approach_deg: f64,
}

/// `None` for fewer than two grasps.
pub fn spread(grasps: &[Grasp]) -> Option<GraspSpread> {
    if grasps.len() < 2 {
        return None;
    }
    let n = grasps.len() as f64;
    let local = grasp_centre_local();
    let centres: Vec<Vector3<f64>> = grasps
        .iter()
        .map(|g| g.rotation * local + g.position)
        .collect();
    let mean = centres.iter().sum::<Vector3<f64>>() / n;
    let position_m = (centres
        .iter()
        .map(|c| (c - mean).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    let approach_sum: Vector3<f64> = grasps.iter().map(|g| g.approach().into_inner()).sum();
    // Opposite approaches cancel; their mean direction is then arbitrary, any axis will do.
    let mean_dir = approach_sum.try_normalize(1e-12).unwrap_or_else(Vector3::z);
    let approach_deg = grasps
        .iter()
        .map(|g| {
            g.approach()
                .dot(&mean_dir)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        })
        .sum::<f64>()
        / n;
    Some(GraspSpread {
        position_m,
        approach_deg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn copies_of_one_grasp_have_no_spread() {
        let g = Grasp::new(UnitQuaternion::identity(), Vector3::new(0.1, 0.0, 0.0));
        let s = spread(&[g; 20]).unwrap();
        assert!(s.position_m < 1e-12 && s.approach_deg < 1e-6, "{s:?}");
        assert!(spread(&[g]).is_none());
    }

    #[test]
    fn two_grasps_two_centimetres_apart_spread_one_centimetre() {
        let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.2);
        let a = Grasp::new(r, Vector3::zeros());
        let b = Grasp::new(r, Vector3::new(0.0, 0.02, 0.0));
        let s = spread(&[a, b]).unwrap();
        assert!((s.position_m - 0.01).abs() < 1e-12, "{s:?}");
        assert!(s.approach_deg < 1e-6);
        // Approaches 20 degrees apart: each is 10 degrees from their mean.
        let c = Grasp::new(
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.2 + 20f64.to_radians()),
            Vector3::zeros(),
        );
        let s = spread(&[a, c]).unwrap();
        assert!((s.approach_deg - 10.0).abs() < 1e-9, "{s:?}");
    }
}
