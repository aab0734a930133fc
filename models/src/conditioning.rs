//! Preparing clouds and grasps for the networks: resampling, centring, the on-the-fly
//! cone labels of Algorithm 1, and conversions between nalgebra and tensor layouts.

use candle_core::Tensor;
use nalgebra::{Isometry3, Point3, Unit, UnitQuaternion, Vector3};
use rand::Rng;

use crate::error::ModelError;
use crate::geometry::{
    ApproachSpace, Grasp, PANDA_CONTROL_POINTS, control_points, symmetric_control_points,
};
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
