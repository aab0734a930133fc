//! Preparing clouds and grasps for the networks: resampling, centring, the on-the-fly
//! cone labels of Algorithm 1, GoNet's discrete approach bins, and conversions between
//! nalgebra and tensor layouts.

use candle_core::Tensor;
use nalgebra::{Isometry3, Point3, Unit, UnitQuaternion, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use crate::geometry::{
    ApproachSpace, Cone, Grasp, PANDA_CONTROL_POINTS, control_points, symmetric_control_points,
};
use crate::nets::cvae::Conditioning;
use crate::nets::pointnet2::{ObjectGrouping, PointNet2Config, centroid, resample_cloud};

/// A cloud resampled to the backbone's size, centred on its centroid (translation
/// equivariance), with its rotation-invariant grouping.
#[derive(Clone, Debug)]
pub struct PreparedCloud {
    /// Centred points, in the frame of the input cloud.
    pub points: Vec<Point3<f32>>,
    /// The centroid that was subtracted (input frame).
    pub centroid: Vector3<f64>,
    pub grouping: ObjectGrouping,
}

impl PreparedCloud {
    pub fn new(config: &PointNet2Config, cloud: &[Point3<f32>]) -> Result<Self, ModelError> {
        if cloud.is_empty() {
            return Err(ModelError::BadInput("the point cloud is empty".into()));
        }
        if !cloud.iter().all(|p| p.coords.iter().all(|c| c.is_finite())) {
            return Err(ModelError::BadInput(
                "the point cloud has non-finite points".into(),
            ));
        }
        let resampled = resample_cloud(cloud, config.num_points);
        let c = centroid(&resampled);
        let cf = c.cast::<f32>();
        let points: Vec<Point3<f32>> = resampled.iter().map(|p| p - cf).collect();
        let grouping = ObjectGrouping::new(config, &points)?;
        Ok(Self {
            points,
            centroid: c,
            grouping,
        })
    }

    /// The centred points rotated into an approach space.
    pub fn in_approach_space(&self, space: &ApproachSpace) -> Vec<Point3<f32>> {
        let mut p = self.points.clone();
        space.points_to_approach(&mut p);
        p
    }

    /// A grasp of the input frame, centred and rotated into the approach space.
    pub fn grasp_to_approach(&self, space: &ApproachSpace, g: &Grasp) -> Grasp {
        space.grasp_to_approach(&Grasp::new(g.rotation, g.position - self.centroid))
    }

    /// A grasp of the (centred) approach space back in the input frame.
    pub fn grasp_from_approach(&self, space: &ApproachSpace, g: &Grasp) -> Grasp {
        let back = space.grasp_from_approach(g);
        Grasp::new(back.rotation, back.position + self.centroid)
    }

    /// A grasp of the input frame relative to the centroid (no rotation): the frame of
    /// the unconditioned and binned CVAEs.
    pub fn centre_grasp(&self, g: &Grasp) -> Grasp {
        Grasp::new(g.rotation, g.position - self.centroid)
    }

    /// The inverse of [`PreparedCloud::centre_grasp`].
    pub fn uncentre_grasp(&self, g: &Grasp) -> Grasp {
        Grasp::new(g.rotation, g.position + self.centroid)
    }
}

/// Most bins per axis (a 64 x 64 one-hot is already far finer than GoNet's).
pub const MAX_BINS_PER_AXIS: usize = 64;

/// GoNet's discretisation of approach directions, in the camera frame (y up): `yaw`
/// equal bins of the azimuth `atan2(v.x, v.z)` over (-pi, pi] and `pitch` equal bins
/// of the elevation `asin(v.y)` over [-pi/2, pi/2] (so -y, top-down, is pitch -pi/2).
/// Bin `k = pitch_index * yaw + yaw_index`. Every direction has exactly one bin: the
/// azimuth wraps (pi and -pi are bin 0's lower edge) and the poles (no azimuth,
/// `atan2(0, 0) = 0`) belong to the first or last pitch row.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ApproachBins {
    pub yaw: usize,
    pub pitch: usize,
}

/// A bin's region: azimuth in [yaw.0, yaw.1), elevation in [pitch.0, pitch.1) (radians;
/// the last pitch row includes pi/2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BinRegion {
    pub yaw: (f64, f64),
    pub pitch: (f64, f64),
}

impl BinRegion {
    /// Solid angle in steradians.
    pub fn solid_angle(&self) -> f64 {
        (self.yaw.1 - self.yaw.0) * (self.pitch.1.sin() - self.pitch.0.sin())
    }
}

/// The unit direction at azimuth `yaw`, elevation `pitch` (inverse of `yaw_pitch`).
pub fn direction_at(yaw: f64, pitch: f64) -> Vector3<f64> {
    Vector3::new(
        pitch.cos() * yaw.sin(),
        pitch.sin(),
        pitch.cos() * yaw.cos(),
    )
}

/// Azimuth and elevation of a unit direction.
pub fn yaw_pitch(v: &Vector3<f64>) -> (f64, f64) {
    (v.x.atan2(v.z), v.y.clamp(-1.0, 1.0).asin())
}

/// Cap lattice size used to share grasps among bins by their overlap with a cone.
const OVERLAP_LATTICE: usize = 4096;

impl ApproachBins {
    pub fn validate(&self) -> Result<(), ModelError> {
        let ok = |n: usize| (1..=MAX_BINS_PER_AXIS).contains(&n);
        if !(ok(self.yaw) && ok(self.pitch)) {
            return Err(ModelError::BadConfig(format!(
                "approach bins must be 1..={MAX_BINS_PER_AXIS} per axis, got yaw {} x pitch {}",
                self.yaw, self.pitch
            )));
        }
        Ok(())
    }

    pub fn count(&self) -> usize {
        self.yaw * self.pitch
    }

    /// The bin of a direction (need not be unit; must be finite and non-zero).
    pub fn bin_of(&self, direction: &Vector3<f64>) -> usize {
        let v = direction.normalize();
        let (mut yaw, pitch) = yaw_pitch(&v);
        if yaw >= std::f64::consts::PI {
            yaw -= std::f64::consts::TAU; // pi is the seam, the start of bin 0
        }
        let guess = |x: f64, lo: f64, width: f64, n: usize| {
            (((x - lo) / width).floor().max(0.0) as usize).min(n - 1)
        };
        let (dy, dp) = self.widths();
        let mut yi = guess(yaw, -std::f64::consts::PI, dy, self.yaw);
        let mut pi = guess(pitch, -std::f64::consts::FRAC_PI_2, dp, self.pitch);
        // The region bounds are the truth: correct a rounding of the division at an edge.
        let (y0, y1) = self.yaw_range(yi);
        if yaw < y0 && yi > 0 {
            yi -= 1;
        } else if yaw >= y1 && yi + 1 < self.yaw {
            yi += 1;
        }
        let (p0, p1) = self.pitch_range(pi);
        if pitch < p0 && pi > 0 {
            pi -= 1;
        } else if pitch >= p1 && pi + 1 < self.pitch {
            pi += 1;
        }
        pi * self.yaw + yi
    }

    fn widths(&self) -> (f64, f64) {
        (
            std::f64::consts::TAU / self.yaw as f64,
            std::f64::consts::PI / self.pitch as f64,
        )
    }

    /// Azimuth bounds of yaw column `i`; the last ends exactly at pi.
    fn yaw_range(&self, i: usize) -> (f64, f64) {
        let d = self.widths().0;
        let lo = -std::f64::consts::PI + i as f64 * d;
        let hi = if i + 1 == self.yaw {
            std::f64::consts::PI
        } else {
            -std::f64::consts::PI + (i + 1) as f64 * d
        };
        (lo, hi)
    }

    /// Elevation bounds of pitch row `i`; the last ends exactly at pi/2.
    fn pitch_range(&self, i: usize) -> (f64, f64) {
        let d = self.widths().1;
        let lo = -std::f64::consts::FRAC_PI_2 + i as f64 * d;
        let hi = if i + 1 == self.pitch {
            std::f64::consts::FRAC_PI_2
        } else {
            -std::f64::consts::FRAC_PI_2 + (i + 1) as f64 * d
        };
        (lo, hi)
    }

    pub fn region(&self, bin: usize) -> BinRegion {
        BinRegion {
            yaw: self.yaw_range(bin % self.yaw),
            pitch: self.pitch_range(bin / self.yaw),
        }
    }

    /// The largest cosine between `axis` (unit) and any direction of the bin's closed
    /// region: 1 inside, else the best point of its edges (two meridian arcs, two
    /// parallels), each maximised in closed form.
    pub fn max_cos_to(&self, bin: usize, axis: &Vector3<f64>) -> f64 {
        if self.bin_of(axis) == bin {
            return 1.0;
        }
        let r = self.region(bin);
        let within = |x: f64, (lo, hi): (f64, f64)| {
            [x, x - std::f64::consts::TAU, x + std::f64::consts::TAU]
                .iter()
                .any(|t| (lo..=hi).contains(t))
        };
        let mut best = f64::NEG_INFINITY;
        // Meridians: cos(p) (a . h(y)) + sin(p) a_y = R cos(p - phi).
        for y in [r.yaw.0, r.yaw.1] {
            let h = axis.x * y.sin() + axis.z * y.cos();
            let phi = axis.y.atan2(h);
            let f = |p: f64| p.cos() * h + p.sin() * axis.y;
            best = best.max(f(r.pitch.0)).max(f(r.pitch.1));
            if within(phi, r.pitch) {
                best = best.max(h.hypot(axis.y));
            }
        }
        // Parallels: cos(p) rho cos(y - theta) + sin(p) a_y.
        let rho = axis.x.hypot(axis.z);
        let theta = axis.x.atan2(axis.z);
        for p in [r.pitch.0, r.pitch.1] {
            let f = |y: f64| p.cos() * (axis.x * y.sin() + axis.z * y.cos()) + p.sin() * axis.y;
            best = best.max(f(r.yaw.0)).max(f(r.yaw.1));
            if within(theta, r.yaw) {
                best = best.max(p.cos() * rho + p.sin() * axis.y);
            }
        }
        best.min(1.0)
    }

    /// Bins whose region intersects the cone, ascending.
    pub fn overlapping(&self, cone: &Cone) -> Vec<usize> {
        let axis = cone.axis().into_inner();
        // A hair of slack: a cone touching an edge exactly picks that bin.
        let cos_a = cone.half_angle().cos() - 1e-12;
        (0..self.count())
            .filter(|&b| self.max_cos_to(b, &axis) >= cos_a)
            .collect()
    }

    /// Share `n` grasps among the bins overlapping `cone`, in proportion to how much of
    /// the cone's cap each covers (measured on a fixed equal-area lattice of the cap;
    /// largest remainders). Returns (bin, count) for every overlapping bin, in bin
    /// order; a bin that only grazes the cone may get 0.
    pub fn split(&self, cone: &Cone, n: usize) -> Vec<(usize, usize)> {
        let bins = self.overlapping(cone);
        let mut hits = vec![0usize; self.count()];
        let axis = cone.axis();
        let (e1, e2) = orthonormal_pair(&axis);
        let cos_a = cone.half_angle().cos();
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        for i in 0..OVERLAP_LATTICE {
            // Equal-area spiral on the cap: cos(theta) uniform in [cos a, 1].
            let c = 1.0 - (i as f64 + 0.5) / OVERLAP_LATTICE as f64 * (1.0 - cos_a);
            let s = (1.0 - c * c).max(0.0).sqrt();
            let phi = i as f64 * golden;
            let v = axis.into_inner() * c + (e1 * phi.cos() + e2 * phi.sin()) * s;
            hits[self.bin_of(&v)] += 1;
        }
        let total: usize = bins.iter().map(|&b| hits[b]).sum();
        let mut out: Vec<(usize, usize, f64)> = bins
            .iter()
            .map(|&b| {
                let exact = n as f64 * hits[b] as f64 / total.max(1) as f64;
                (b, exact.floor() as usize, exact - exact.floor())
            })
            .collect();
        // Floors leave fewer than one grasp per bin to hand out.
        let left = n.saturating_sub(out.iter().map(|o| o.1).sum::<usize>());
        let mut order: Vec<usize> = (0..out.len()).collect();
        order.sort_by(|&i, &j| out[j].2.total_cmp(&out[i].2).then(i.cmp(&j)));
        for &i in order.iter().take(left) {
            out[i].1 += 1;
        }
        out.into_iter().map(|(b, k, _)| (b, k)).collect()
    }

    /// The one-hot row of a bin.
    pub fn one_hot(&self, bin: usize) -> Vec<f32> {
        let mut row = vec![0.0; self.count()];
        row[bin] = 1.0;
        row
    }
}

/// The condition columns of one example: `[alpha]` (radians) for CAPGrasp, nothing
/// unconditioned, the one-hot bin of `approach` (cloud frame) for GoNet.
pub fn condition_row(condition: &Conditioning, alpha: f64, approach: &Vector3<f64>) -> Vec<f32> {
    match condition {
        Conditioning::Alpha => vec![alpha as f32],
        Conditioning::Unconditioned => Vec::new(),
        Conditioning::Bins(bins) => bins.one_hot(bins.bin_of(approach)),
    }
}

/// Stage 1 and 2 of Algorithm 1: alpha ~ U(0, alpha_max] and v_A uniform (by area) on
/// the spherical cap of half-angle alpha around the grasp's approach `v_g`.
pub fn sample_cone_label<R: Rng>(
    v_g: &Unit<Vector3<f64>>,
    alpha_max: f64,
    rng: &mut R,
) -> (f64, Unit<Vector3<f64>>) {
    // U(0, a]: 1 - U[0, 1) lies in (0, 1].
    let alpha = alpha_max * (1.0 - rng.random::<f64>());
    let cos_t = 1.0 - rng.random::<f64>() * (1.0 - alpha.cos());
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = rng.random::<f64>() * std::f64::consts::TAU;
    let (e1, e2) = orthonormal_pair(v_g);
    let v = v_g.into_inner() * cos_t + (e1 * phi.cos() + e2 * phi.sin()) * sin_t;
    (alpha, Unit::new_normalize(v))
}

/// Two unit vectors completing `v` to an orthonormal basis.
pub fn orthonormal_pair(v: &Unit<Vector3<f64>>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = v.cross(&helper).normalize();
    let e2 = v.cross(&e1);
    (e1, e2)
}

/// The encoder's grasp input: [w, x, y, z] (w >= 0) and the position / `scale`.
pub fn grasp_features(g: &Grasp, scale: f32) -> [f32; 7] {
    let q = g.wxyz();
    let p = g.position;
    [
        q[0] as f32,
        q[1] as f32,
        q[2] as f32,
        q[3] as f32,
        (p.x as f32) / scale,
        (p.y as f32) / scale,
        (p.z as f32) / scale,
    ]
}

/// The rigid shape the discriminator's prefixes ([`control_points_f32`]) place: the
/// control points in the gripper frame, for
/// [`BatchGrouping::with_rigid_prefix`](crate::nets::BatchGrouping::with_rigid_prefix).
pub fn control_point_shape() -> Vec<Point3<f64>> {
    PANDA_CONTROL_POINTS
        .iter()
        .map(|p| Point3::from(*p))
        .collect()
}

/// The 6 control points h(g) as f32 points (the discriminator's prefix).
pub fn control_points_f32(g: &Grasp) -> Vec<Point3<f32>> {
    control_points(g, &PANDA_CONTROL_POINTS)
        .iter()
        .map(|p| p.cast::<f32>())
        .collect()
}

/// h(g) and its finger-swapped twin, flattened for (M, 6, 3) target tensors.
pub fn control_point_targets(grasps: &[Grasp]) -> (Vec<f32>, Vec<f32>) {
    let mut a = Vec::with_capacity(grasps.len() * 18);
    let mut b = Vec::with_capacity(grasps.len() * 18);
    for g in grasps {
        for p in control_points(g, &PANDA_CONTROL_POINTS) {
            a.extend_from_slice(&[p.x as f32, p.y as f32, p.z as f32]);
        }
        for p in symmetric_control_points(g, &PANDA_CONTROL_POINTS) {
            b.extend_from_slice(&[p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    (a, b)
}

/// Decoded (M, 4) quaternions and (M, 3) translations back to grasps. A degenerate
/// quaternion (never produced by a finite network) falls back to the identity.
pub fn grasps_from_tensors(q: &Tensor, t: &Tensor) -> Result<Vec<Grasp>, ModelError> {
    let q: Vec<Vec<f32>> = q.to_vec2()?;
    let t: Vec<Vec<f32>> = t.to_vec2()?;
    Ok(q.iter()
        .zip(&t)
        .map(|(q, t)| {
            let qq = nalgebra::Quaternion::new(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64);
            let rot = if qq.norm() > 1e-9 && qq.coords.iter().all(|v| v.is_finite()) {
                UnitQuaternion::from_quaternion(qq)
            } else {
                UnitQuaternion::identity()
            };
            Grasp::new(rot, Vector3::new(t[0] as f64, t[1] as f64, t[2] as f64))
        })
        .collect())
}

/// Object-frame grasp seen from a camera.
pub fn grasp_in_camera(camera_from_object: &Isometry3<f64>, g: &Grasp) -> Grasp {
    g.transformed_by(camera_from_object)
}
