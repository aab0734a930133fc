//! Cloud-based feasibility of a grasp, f(g | cloud) in [0, 1]: an extension beyond the
//! paper, which trusts the discriminator alone.
//!
//! The discriminator sees the gripper only through its six control points, so a grasp
//! whose palm or fingers pass through observed points, or whose pads close on empty
//! space, can still score high, and refinement seeks such errors out. f looks at the
//! observed points alone (what the sampler is given; no mesh), in the gripper frame of
//! each grasp, against the open hand of the gripper description:
//!
//! - **collision**: the points inside the palm box or either open finger box (the
//!   fingers at the full opening), counted softly: a point's weight ramps from 0 at
//!   `margin` outside a box to 1 at `margin` inside it, so scan noise at a surface
//!   counts half and a hand moved by a millimetre changes the count by a little. The
//!   first `stray_points` of that count are free (an outlier or two does not veto a
//!   grasp); beyond them each point multiplies f by `exp(-collision_weight)`.
//! - **closing on nothing**: the points in the region the pads sweep when they close
//!   (x in [-opening/2, opening/2], the pads' width in y, the pads' contact range in z),
//!   counted with the same soft weight, saturate as `1 - exp(-n / closing_points)`.
//!
//! - **slanted contacts** (with `contact_weight` > 0): where each pad first touches the
//!   points between the pads (the extreme point along the closing axis on that side),
//!   the surface normal is the smallest principal axis of the points within
//!   `contact_radius`; a pad closing on a surface slanted beyond the friction cone
//!   slides off, so the factor falls from 1 (normals within `contact_cone_deg` of the
//!   closing axis on both sides) to `1 - contact_weight` (either side beyond
//!   `contact_cone_outer_deg`). A side with fewer than `contact_min_points` neighbours
//!   (a depth view's hidden back), or whose plane is seen edge-on (normal more than 80
//!   degrees from the axis: a depth view's silhouette looks the same), is no evidence
//!   and counts as aligned; an edge or corner under the pad (no plane) counts as not
//!   aligned. This is the antipodal heuristic's test, made from the cloud alone.
//!
//! f = exp(-collision_weight * max(0, n_hand - stray_points)) * (1 - exp(-n_between /
//! closing_points)) * contact. It is smooth enough for Metropolis-Hastings (every factor moves
//! continuously with the pose) and cheap: plain f32 loops over the cloud in each
//! grasp's frame, rayon over grasps. The sampler multiplies it into the target of
//! refinement and into the ranking score (see [`crate::sampler::Sampler::feasibility`]).

use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use crate::geometry::Grasp;
use crate::gripper::{BoxShape, Gripper};

/// Below this many point-grasp pairs the term runs on the calling thread.
const PARALLEL_WORK: usize = 32 * 1024;

/// How (and whether) the feasibility term enters refinement and ranking.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeasibilityConfig {
    /// Off: refinement's target and the ranking are the discriminator's alone (the
    /// paper's sampler, bit for bit).
    pub enabled: bool,
    /// Half-width of the soft boundary of every box, metres (scan noise).
    pub margin: f64,
    /// Soft count of points inside the hand that costs nothing.
    pub stray_points: f64,
    /// Each further point inside the hand multiplies f by exp(-collision_weight).
    pub collision_weight: f64,
    /// Points between the pads at which the closing factor reaches 1 - 1/e.
    pub closing_points: f64,
    /// Depth of the slanted-contact factor in [0, 1]; 0 leaves it out.
    pub contact_weight: f64,
    /// Neighbourhood of a contact whose plane gives its surface normal, metres.
    pub contact_radius: f64,
    /// Normals within this angle of the closing axis are fully aligned, degrees.
    pub contact_cone_deg: f64,
    /// Normals beyond this angle are not aligned at all, degrees.
    pub contact_cone_outer_deg: f64,
    /// Fewer neighbours than this: the side's normal is unknown (no penalty).
    pub contact_min_points: usize,
}

impl Default for FeasibilityConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            margin: 0.0025,
            stray_points: 1.5,
            collision_weight: 1.0,
            closing_points: 3.0,
            contact_weight: 0.0,
            contact_radius: 0.006,
            contact_cone_deg: 20.0,
            contact_cone_outer_deg: 45.0,
            contact_min_points: 6,
        }
    }
}

impl FeasibilityConfig {
    /// The term switched off (the other parameters at their defaults).
    pub fn disabled() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        let counts_ok = ok(self.margin) && ok(self.stray_points) && ok(self.collision_weight);
        if !(counts_ok && self.closing_points.is_finite() && self.closing_points > 0.0) {
            return Err(ModelError::BadConfig(format!(
                "feasibility needs finite margin, stray_points, collision_weight >= 0 and \
                 closing_points > 0, got {self:?}"
            )));
        }
        let contact_ok = (0.0..=1.0).contains(&self.contact_weight)
            && self.contact_radius.is_finite()
            && self.contact_radius > 0.0
            && self.contact_cone_deg >= 0.0
            && self.contact_cone_deg < self.contact_cone_outer_deg
            && self.contact_cone_outer_deg <= 90.0
            && self.contact_min_points >= 3;
        if !contact_ok {
            return Err(ModelError::BadConfig(format!(
                "feasibility's contact factor needs contact_weight in [0, 1], contact_radius > 0, \
                 0 <= contact_cone_deg < contact_cone_outer_deg <= 90 and contact_min_points >= 3, \
                 got {self:?}"
            )));
        }
        Ok(())
    }
}

/// Soft point counts of one grasp.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PointCounts {
    /// Points inside the palm or an open finger.
    pub in_hand: f32,
    /// Points in the region the pads sweep when closing.
    pub between_pads: f32,
    /// The slanted-contact factor in [1 - contact_weight, 1] (1 when it is off).
    pub contact: f32,
}

/// An axis-aligned box in the gripper frame, f32.
#[derive(Clone, Copy, Debug)]
struct Box3 {
    centre: [f32; 3],
    half: [f32; 3],
}

impl Box3 {
    fn from_shape(b: &BoxShape) -> Self {
        Self {
            centre: b.center.map(|v| v as f32),
            half: b.half_extents.map(|v| v as f32),
        }
    }

    /// Signed Chebyshev distance: > 0 outside (the largest per-axis excess), < 0 inside.
    #[inline(always)]
    fn distance(&self, p: &[f32; 3]) -> f32 {
        let d0 = (p[0] - self.centre[0]).abs() - self.half[0];
        let d1 = (p[1] - self.centre[1]).abs() - self.half[1];
        let d2 = (p[2] - self.centre[2]).abs() - self.half[2];
        d0.max(d1).max(d2)
    }
}

/// The feasibility term for one gripper and config, ready to evaluate.
#[derive(Clone, Debug)]
pub struct CloudFeasibility {
    /// Palm, +x finger, -x finger (open).
    solid: [Box3; 3],
    closing: Box3,
    /// Bounds of all four boxes grown by the margin: points outside count nothing.
    bounds: Box3,
    margin: f32,
    config: FeasibilityConfig,
}

impl CloudFeasibility {
    pub fn new(gripper: &Gripper, config: &FeasibilityConfig) -> Result<Self, ModelError> {
        config.validate()?;
        let f = &gripper.finger;
        let open = gripper.max_opening;
        let closing = BoxShape {
            center: [0.0, 0.0, (f.pad_z_min + f.pad_z_max) / 2.0],
            half_extents: [open / 2.0, f.half_width, (f.pad_z_max - f.pad_z_min) / 2.0],
        };
        let shapes = [
            gripper.palm,
            gripper.finger_box(1.0, open),
            gripper.finger_box(-1.0, open),
            closing,
        ];
        let m = config.margin;
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for s in &shapes {
            for i in 0..3 {
                lo[i] = lo[i].min(s.center[i] - s.half_extents[i] - m);
                hi[i] = hi[i].max(s.center[i] + s.half_extents[i] + m);
            }
        }
        let bounds = BoxShape {
            center: std::array::from_fn(|i| (lo[i] + hi[i]) / 2.0),
            half_extents: std::array::from_fn(|i| (hi[i] - lo[i]) / 2.0),
        };
        Ok(Self {
            solid: [
                Box3::from_shape(&shapes[0]),
                Box3::from_shape(&shapes[1]),
                Box3::from_shape(&shapes[2]),
            ],
            closing: Box3::from_shape(&shapes[3]),
            bounds: Box3::from_shape(&bounds),
            margin: m as f32,
            config: config.clone(),
        })
    }

    /// The Franka Panda's hand (the gripper the networks are trained for).
    pub fn franka_panda(config: &FeasibilityConfig) -> Result<Self, ModelError> {
        Self::new(&Gripper::franka_panda(), config)
    }

    pub fn config(&self) -> &FeasibilityConfig {
        &self.config
    }

    /// A point's weight for a box at signed distance `d`: 1 deep inside, 0 far outside,
    /// linear across `[-margin, margin]` (a step at the surface without a margin).
    #[inline(always)]
    fn weight(&self, d: f32) -> f32 {
        if self.margin > 0.0 {
            (0.5 - d / (2.0 * self.margin)).clamp(0.0, 1.0)
        } else {
            f32::from(u8::from(d <= 0.0))
        }
    }

    /// Soft counts of the points of `cloud` (same frame as `grasp`) in the open hand
    /// and between its pads.
    pub fn counts(&self, grasp: &Grasp, cloud: &[Point3<f32>]) -> PointCounts {
        // Gripper frame: l = R^T (p - t).
        let r = grasp.rotation.to_rotation_matrix();
        let m = r.matrix();
        let rt: [[f32; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m[(j, i)] as f32));
        let t = grasp.position.map(|v| v as f32);
        let mut counts = PointCounts {
            contact: 1.0,
            ..PointCounts::default()
        };
        let contacts_on = self.config.contact_weight > 0.0;
        let contact_radius = self.config.contact_radius as f32;
        // Points near the closing region, gripper frame: the contacts' neighbourhoods.
        let mut near: Vec<[f32; 3]> = Vec::new();
        for p in cloud {
            let d = [p.x - t.x, p.y - t.y, p.z - t.z];
            let l: [f32; 3] =
                std::array::from_fn(|i| rt[i][0] * d[0] + rt[i][1] * d[1] + rt[i][2] * d[2]);
            if self.bounds.distance(&l) > 0.0 {
                continue;
            }
            let solid = self
                .solid
                .iter()
                .map(|b| b.distance(&l))
                .fold(f32::INFINITY, f32::min);
            counts.in_hand += self.weight(solid);
            let closing = self.closing.distance(&l);
            counts.between_pads += self.weight(closing);
            if contacts_on && closing <= contact_radius {
                near.push(l);
            }
        }
        if contacts_on {
            counts.contact = self.contact_factor(&near);
        }
        counts
    }

    /// The slanted-contact factor from the points near the closing region (gripper
    /// frame): each side's first contact, its neighbours' plane, the plane's tilt
    /// against the closing axis x.
    fn contact_factor(&self, near: &[[f32; 3]]) -> f32 {
        let c = &self.config;
        let inside = |p: &&[f32; 3]| self.closing.distance(p) <= 0.0;
        let r2 = (c.contact_radius * c.contact_radius) as f32;
        let (cos_in, cos_out) = (
            c.contact_cone_deg.to_radians().cos() as f32,
            c.contact_cone_outer_deg.to_radians().cos() as f32,
        );
        let mut worst = 1.0f32;
        for side in [1.0f32, -1.0] {
            let Some(contact) = near
                .iter()
                .filter(inside)
                .max_by(|a, b| (side * a[0]).total_cmp(&(side * b[0])))
            else {
                continue;
            };
            let hood: Vec<&[f32; 3]> = near
                .iter()
                .filter(|p| (0..3).map(|i| (p[i] - contact[i]).powi(2)).sum::<f32>() <= r2)
                .collect();
            if hood.len() < c.contact_min_points {
                continue;
            }
            let Some((normal, flatness)) = plane_normal(&hood) else {
                continue;
            };
            // A face seen edge-on ends where the scan stopped seeing it (a depth view's
            // silhouette) as often as at a real rim: no evidence either way.
            if flatness <= MAX_CONTACT_FLATNESS && normal[0].abs() < EDGE_ON_COS {
                continue;
            }
            // An edge or corner under the pad (no plane) holds no better than a slant.
            let aligned = if flatness > MAX_CONTACT_FLATNESS {
                0.0
            } else {
                ((normal[0].abs() - cos_out) / (cos_in - cos_out)).clamp(0.0, 1.0)
            };
            worst = worst.min(aligned);
        }
        1.0 - c.contact_weight as f32 * (1.0 - worst)
    }

    /// f from the soft counts.
    pub fn value(&self, counts: &PointCounts) -> f32 {
        let c = &self.config;
        let excess = (f64::from(counts.in_hand) - c.stray_points).max(0.0);
        let collision = (-c.collision_weight * excess).exp();
        let closing = 1.0 - (-f64::from(counts.between_pads) / c.closing_points).exp();
        (collision * closing) as f32 * counts.contact
    }

    /// f(g | cloud) of each grasp, in order. `cloud` and the grasps share one frame.
    pub fn scores(&self, grasps: &[Grasp], cloud: &[Point3<f32>]) -> Vec<f32> {
        let one = |g: &Grasp| self.value(&self.counts(g, cloud));
        if grasps.len() * cloud.len() >= PARALLEL_WORK && grasps.len() > 1 {
            grasps.par_iter().map(one).collect()
        } else {
            grasps.iter().map(one).collect()
        }
    }
}

/// A contact neighbourhood whose smallest principal variance exceeds this share of the
/// middle one is not a plane (an edge or a corner): 0.3 is a 90-degree edge's ~0.5 and a
/// 1 cm sphere's cap of 6 mm radius ~0.04, with room for 0.5 mm scan noise.
const MAX_CONTACT_FLATNESS: f32 = 0.3;

/// cos 80 degrees: a contact plane whose normal is this far from the closing axis is a
/// face seen edge-on.
const EDGE_ON_COS: f32 = 0.173_648_18;

/// The unit normal of the plane through `points` (the covariance's smallest principal
/// axis) and the ratio of the smallest to the middle principal variance (0 for a
/// perfect plane); `None` when the points are collinear.
fn plane_normal(points: &[&[f32; 3]]) -> Option<([f32; 3], f32)> {
    let n = points.len() as f32;
    let mean: [f32; 3] = std::array::from_fn(|i| points.iter().map(|p| p[i]).sum::<f32>() / n);
    let mut cov = nalgebra::Matrix3::<f32>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(p[0] - mean[0], p[1] - mean[1], p[2] - mean[2]);
        cov += d * d.transpose();
    }
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    // A line of points (two tiny eigenvalues) has no plane.
    if eig.eigenvalues[order[1]] <= 1e-12 {
        return None;
    }
    let flatness = eig.eigenvalues[order[0]].max(0.0) / eig.eigenvalues[order[1]];
    let v = eig.eigenvectors.column(order[0]);
    let norm = v.norm();
    (norm > 0.0).then(|| ([v[0] / norm, v[1] / norm, v[2] / norm], flatness))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_soft_weight_ramps_across_the_margin() {
        let f = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
        assert_eq!(f.weight(-0.01), 1.0);
        assert_eq!(f.weight(0.01), 0.0);
        assert!((f.weight(0.0) - 0.5).abs() < 1e-6);
        let hard = CloudFeasibility::franka_panda(&FeasibilityConfig {
            margin: 0.0,
            ..FeasibilityConfig::default()
        })
        .unwrap();
        assert_eq!(hard.weight(0.0), 1.0);
        assert_eq!(hard.weight(1e-6), 0.0);
    }

    #[test]
    fn bad_configs_are_rejected() {
        for bad in [
            FeasibilityConfig {
                margin: -1.0,
                ..FeasibilityConfig::default()
            },
            FeasibilityConfig {
                closing_points: 0.0,
                ..FeasibilityConfig::default()
            },
            FeasibilityConfig {
                collision_weight: f64::NAN,
                ..FeasibilityConfig::default()
            },
        ] {
            assert!(CloudFeasibility::franka_panda(&bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn value_combines_collision_and_closing() {
        let f = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
        let v = |in_hand, between_pads| {
            f.value(&PointCounts {
                in_hand,
                between_pads,
                contact: 1.0,
            })
        };
        // Stray points are free; many points between the pads saturate at 1.
        assert!((v(1.0, 60.0) - 1.0).abs() < 1e-6);
        assert!(v(0.0, 0.0) == 0.0);
        assert!(v(10.0, 60.0) < 1e-3);
        assert!(v(0.0, 3.0) > 0.6 && v(0.0, 3.0) < 0.65);
    }
}
