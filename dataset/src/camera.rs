//! A simulated depth camera: pinhole intrinsics, ray casting against the object's BVH,
//! an optional depth noise model, and the partial cloud resampled to N points.
//!
//! Camera frame (see `capgrasp_models::geometry::frames`): OpenGL style, x right, y up,
//! the camera looks along -z. Pixels: u to the right, v downward, the pixel centre
//! of (u, v) at (u + 0.5, v + 0.5).

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::mesh::ObjectMesh;

/// Pinhole intrinsics in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Kinect v2 depth camera (512 x 424, about 70 x 60 degrees).
    pub fn kinect_v2() -> Self {
        Self {
            width: 512,
            height: 424,
            fx: 365.5,
            fy: 365.5,
            cx: 254.9,
            cy: 205.4,
        }
    }

    /// RealSense D415-like depth stream at 640 x 480 (about 55 x 43 degrees).
    pub fn realsense_d415() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 616.0,
            fy: 616.0,
            cx: 319.5,
            cy: 239.5,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let ok = self.width > 0
            && self.height > 0
            && self.width <= 8192
            && self.height <= 8192
            && [self.fx, self.fy].iter().all(|f| f.is_finite() && *f > 0.0)
            && [self.cx, self.cy].iter().all(|c| c.is_finite());
        if ok {
            Ok(())
        } else {
            Err(format!(
                "invalid camera intrinsics {self:?}: sizes must be 1..=8192 and focal lengths positive"
            ))
        }
    }

    /// Pixel coordinates (u, v) and depth (> 0, along -z) of a camera-frame point in
    /// front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let depth = -p.z;
        if depth.is_nan() || depth <= 0.0 {
            return None;
        }
        Some((
            self.cx + self.fx * p.x / depth,
            self.cy - self.fy * p.y / depth,
            depth,
        ))
    }

    /// The camera-frame point at pixel coordinates (u, v) and depth.
    pub fn unproject(&self, u: f64, v: f64, depth: f64) -> Point3<f64> {
        Point3::new(
            (u - self.cx) / self.fx * depth,
            -(v - self.cy) / self.fy * depth,
            -depth,
        )
    }

    /// Unit direction of the ray through the centre of pixel (u, v), camera frame.
    pub fn pixel_ray(&self, u: u32, v: u32) -> Vector3<f64> {
        self.unproject(u as f64 + 0.5, v as f64 + 0.5, 1.0)
            .coords
            .normalize()
    }
}

/// Depth noise: Gaussian along the ray with sigma = `sigma_const + sigma_quadratic * d^2`
/// (structured-light and time-of-flight sensors grow roughly with d^2), and pixels lost
/// with probability `dropout`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseModel {
    pub sigma_const: f64,
    pub sigma_quadratic: f64,
    pub dropout: f64,
}

impl Default for NoiseModel {
    /// About 1 mm at half a metre, no dropout.
    fn default() -> Self {
        Self {
            sigma_const: 0.0005,
            sigma_quadratic: 0.002,
            dropout: 0.0,
        }
    }
}

impl NoiseModel {
    pub fn none() -> Self {
        Self {
            sigma_const: 0.0,
            sigma_quadratic: 0.0,
            dropout: 0.0,
        }
    }

    fn sigma(&self, depth: f64) -> f64 {
        self.sigma_const + self.sigma_quadratic * depth * depth
    }
}

/// How views are rendered.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    pub intrinsics: Intrinsics,
    /// Camera distance from the object's centre, metres: uniform in [min, max].
    pub distance: [f64; 2],
    pub noise: NoiseModel,
    /// Points per view after resampling (the models' N).
    pub points: usize,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            intrinsics: Intrinsics::realsense_d415(),
            distance: [0.35, 0.6],
            noise: NoiseModel::default(),
            points: 1024,
        }
    }
}

impl CameraConfig {
    pub fn validate(&self) -> Result<(), String> {
        self.intrinsics.validate()?;
        let [lo, hi] = self.distance;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 10.0) {
            return Err(format!(
                "camera distance {:?} must satisfy 0 < min <= max <= 10 m",
                self.distance
            ));
        }
        let n = &self.noise;
        if !(n.sigma_const >= 0.0
            && n.sigma_quadratic >= 0.0
            && n.sigma_const.is_finite()
            && n.sigma_quadratic.is_finite())
        {
            return Err("noise sigmas must be finite and non-negative".into());
        }
        if !(0.0..1.0).contains(&n.dropout) {
            return Err(format!("noise dropout {} must be in [0, 1)", n.dropout));
        }
        if self.points == 0 || self.points > 65536 {
            return Err(format!(
                "points per view {} must be in 1..=65536",
                self.points
            ));
        }
        Ok(())
    }
}

/// Pose of a camera at `eye` looking at `target`, as the transform from object
/// coordinates to camera coordinates. `up` only fixes the roll (must not be parallel
/// to the viewing direction).
pub fn look_at(
    eye: &Point3<f64>,
    target: &Point3<f64>,
    up: &Vector3<f64>,
) -> Option<Isometry3<f64>> {
    // The camera looks along its -z, so +z points from the target back to the eye.
    let z = (eye - target).try_normalize(1e-12)?;
    let x = up.cross(&z).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    let obj_from_cam = Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    Some(obj_from_cam.inverse())
}

/// Every camera pixel's first surface hit, as camera-frame points (noise-free), in
/// row-major pixel order. Only pixels whose ray can reach the object's bounding sphere
/// are cast. Returns the points and the number of rays cast.
pub fn render(
    object: &ObjectMesh,
    intrinsics: &Intrinsics,
    cam_from_obj: &Isometry3<f64>,
) -> (Vec<RenderedPixel>, usize) {
    let obj_from_cam = cam_from_obj.inverse();
    let (centre, radius) = object.bounding_sphere();
    let c_cam = cam_from_obj * centre.cast::<f64>();
    let r = radius as f64 * 1.01 + 1e-4;
    let eye = obj_from_cam.translation.vector.cast::<f32>();
    let depth = -c_cam.z;
    // Pixel window covering the bounding sphere (the whole image if the camera is inside it).
    let (u0, u1, v0, v1) = if depth > r {
        // Every point of the sphere has |x| <= |x_c| + r and depth >= depth_c - r.
        let half_u = intrinsics.fx * (c_cam.x.abs() + r) / (depth - r) + 1.0;
        let half_v = intrinsics.fy * (c_cam.y.abs() + r) / (depth - r) + 1.0;
        let clamp = |x: f64, hi: u32| x.floor().clamp(0.0, hi as f64) as u32;
        (
            clamp(intrinsics.cx - half_u, intrinsics.width),
            clamp(intrinsics.cx + half_u + 1.0, intrinsics.width),
            clamp(intrinsics.cy - half_v, intrinsics.height),
            clamp(intrinsics.cy + half_v + 1.0, intrinsics.height),
        )
    } else {
        (0, intrinsics.width, 0, intrinsics.height)
    };
    let max_dist = (depth + r + 1.0) as f32;
    let mut out = Vec::new();
    let mut rays = 0;
    for v in v0..v1 {
        for u in u0..u1 {
            let d_cam = intrinsics.pixel_ray(u, v);
            // Cheap reject: rays that miss the bounding sphere.
            let along = c_cam.coords.dot(&d_cam);
            if (c_cam.coords - d_cam * along).norm_squared() > r * r {
                continue;
            }
            rays += 1;
            let d_obj = (obj_from_cam.rotation * d_cam).cast::<f32>();
            if let Some(hit) = object.cast(&Point3::from(eye), &d_obj, max_dist) {
                let p_cam = Point3::from(d_cam * hit.distance as f64);
                out.push(RenderedPixel {
                    u,
                    v,
                    point: p_cam,
                    normal_obj: hit.normal,
                });
            }
        }
    }
    (out, rays)
}

/// One pixel of a rendered depth image.
#[derive(Clone, Copy, Debug)]
pub struct RenderedPixel {
    pub u: u32,
    pub v: u32,
    /// Camera-frame surface point (noise-free).
    pub point: Point3<f64>,
    /// Outward surface normal in the object frame.
    pub normal_obj: Vector3<f32>,
}

/// A rendered partial view, ready for the models.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// `points` points in the camera frame, minus `centroid`.
    pub cloud: Vec<Point3<f32>>,
    /// Object frame to camera frame.
    pub cam_from_obj: Isometry3<f64>,
    /// The mean of the resampled points in the camera frame, subtracted from `cloud`.
    pub centroid: Vector3<f64>,
    /// Pixels that saw the object before resampling.
    pub visible_pixels: usize,
}

impl View {
    /// Object frame to the view's centred camera frame (the frame of `cloud`).
    pub fn view_from_obj(&self) -> Isometry3<f64> {
        Translation3::from(-self.centroid) * self.cam_from_obj
    }
}

/// A random camera pose around the object: direction uniform on the sphere, distance
/// uniform in the configured range, random roll, aimed at the bounding-box centre.
pub fn random_pose(
    object: &ObjectMesh,
    config: &CameraConfig,
    rng: &mut impl Rng,
) -> Isometry3<f64> {
    let (centre, _) = object.bounding_sphere();
    let target = centre.cast::<f64>();
    loop {
        let dir = random_unit(rng);
        let dist = if config.distance[0] < config.distance[1] {
            rng.random_range(config.distance[0]..=config.distance[1])
        } else {
            config.distance[0]
        };
        let up = random_unit(rng);
        if let Some(p) = look_at(&(target + dir * dist), &target, &up) {
            return p;
        }
    }
}

pub(crate) fn random_unit(rng: &mut impl Rng) -> Vector3<f64> {
    let z: f64 = rng.random_range(-1.0..1.0);
    let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let s = (1.0 - z * z).sqrt();
    Vector3::new(s * a.cos(), s * a.sin(), z)
}

/// Renders one view from `cam_from_obj`: ray cast, noise, resampling to `points` by
/// farthest point sampling (or, with fewer visible pixels, all pixels plus random
/// repeats), centring. `None` when the object is not in the image.
pub fn render_view(
    object: &ObjectMesh,
    config: &CameraConfig,
    cam_from_obj: &Isometry3<f64>,
    seed: u64,
) -> Option<View> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (pixels, _) = render(object, &config.intrinsics, cam_from_obj);
    let noise = &config.noise;
    let mut pts: Vec<Point3<f32>> = Vec::with_capacity(pixels.len());
    for px in &pixels {
        if noise.dropout > 0.0 && rng.random::<f64>() < noise.dropout {
            continue;
        }
        let depth = -px.point.z;
        let sigma = noise.sigma(depth);
        let p = if sigma > 0.0 {
            let n = Normal::new(0.0, sigma)
                .expect("finite sigma")
                .sample(&mut rng);
            // Noise moves the point along its pixel ray.
            px.point * ((depth + n) / depth)
        } else {
            px.point
        };
        pts.push(p.cast::<f32>());
    }
    if pts.is_empty() {
        return None;
    }
    let visible = pts.len();
    let mut idx = capgrasp_scan::farthest_point_sample(&pts, config.points, rng.random());
    while idx.len() < config.points {
        idx.push(rng.random_range(0..visible));
    }
    let chosen: Vec<Point3<f32>> = idx.iter().map(|&i| pts[i]).collect();
    let centroid = chosen
        .iter()
        .fold(Vector3::zeros(), |s, p| s + p.coords.cast::<f64>())
        / chosen.len() as f64;
    let c32 = centroid.cast::<f32>();
    let cloud = chosen.iter().map(|p| p - c32).collect();
    Some(View {
        cloud,
        cam_from_obj: *cam_from_obj,
        centroid,
        visible_pixels: visible,
    })
}

/// `count` views from random poses, each from its own sub-seed so a view does not
/// depend on how many came before it. Poses that miss the object are redrawn.
pub fn random_views(
    object: &ObjectMesh,
    config: &CameraConfig,
    count: usize,
    seed: u64,
) -> Vec<View> {
    let mut views = Vec::with_capacity(count);
    let mut attempt = 0u64;
    while views.len() < count && attempt < 8 * count as u64 + 8 {
        let s = crate::seeds::mix(seed, attempt);
        attempt += 1;
        let mut rng = ChaCha8Rng::seed_from_u64(s);
        let pose = random_pose(object, config, &mut rng);
        if let Some(v) = render_view(object, config, &pose, rng.random()) {
            views.push(v);
        }
    }
    views
}

/// `count` fused-scan clouds: the object's whole outer surface as a multi-view scan
/// fusion gives it (area-weighted samples, Gaussian noise of `noise_sigma` metres,
/// farthest point sampling to `points`), each in a random frame (a rotation of the
/// object frame, so grasps map as for camera views) and centred. Surface buried inside
/// another part of a union is never sampled.
pub fn fused_views(
    object: &ObjectMesh,
    count: usize,
    points: usize,
    noise_sigma: f64,
    seed: u64,
) -> Vec<View> {
    (0..count)
        .filter_map(|v| {
            let mut rng = ChaCha8Rng::seed_from_u64(crate::seeds::mix(seed, v as u64));
            let dense = points.saturating_mul(8);
            let areas: Vec<f64> = object.parts.iter().map(|p| p.area()).collect();
            let total: f64 = areas.iter().sum();
            let mut pts: Vec<Point3<f32>> = Vec::with_capacity(dense);
            let noise = Normal::new(0.0, noise_sigma.max(0.0)).expect("finite sigma");
            for (i, part) in object.parts.iter().enumerate() {
                let n = (dense as f64 * areas[i] / total).ceil() as usize;
                let (samples, _) =
                    capgrasp_scan::sample_surface(&part.vertices, &part.triangles, n, rng.random());
                let multi = object.parts.len() > 1;
                for p in samples {
                    if multi && object.inside_other_part(&p, Some(i)) {
                        continue;
                    }
                    let jitter = Vector3::from_fn(|_, _| noise.sample(&mut rng) as f32);
                    pts.push(p + jitter);
                }
            }
            if pts.is_empty() {
                return None;
            }
            // A normalised 4-D Gaussian is a uniformly distributed rotation.
            let unit = Normal::new(0.0, 1.0).expect("unit normal");
            let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                unit.sample(&mut rng) + 1e-12,
                unit.sample(&mut rng),
                unit.sample(&mut rng),
                unit.sample(&mut rng),
            ));
            let cam_from_obj = Isometry3::from_parts(Translation3::identity(), rotation);
            let rotated: Vec<Point3<f32>> = pts
                .iter()
                .map(|p| (cam_from_obj * p.cast::<f64>()).cast::<f32>())
                .collect();
            let idx = capgrasp_scan::farthest_point_sample(&rotated, points, rng.random());
            let chosen: Vec<Point3<f32>> = idx.iter().map(|&i| rotated[i]).collect();
            let centroid = chosen
                .iter()
                .fold(Vector3::zeros(), |s, p| s + p.coords.cast::<f64>())
                / chosen.len() as f64;
            let c32 = centroid.cast::<f32>();
            Some(View {
                cloud: chosen.iter().map(|p| p - c32).collect(),
                cam_from_obj,
                centroid,
                visible_pixels: rotated.len(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::ObjectMesh;
    use crate::procedural::{self, ShapeKind};

    fn obj(kind: ShapeKind, seed: u64) -> ObjectMesh {
        ObjectMesh::from_parts(procedural::generate(kind, seed)).unwrap()
    }

    #[test]
    fn project_unproject_round_trip_on_the_mesh() {
        let o = obj(ShapeKind::Mug, 1);
        let k = Intrinsics::kinect_v2();
        let pose = look_at(
            &Point3::new(0.3, -0.4, 0.2),
            &Point3::origin(),
            &Vector3::z(),
        )
        .unwrap();
        let (pixels, rays) = render(&o, &k, &pose);
        assert!(pixels.len() > 200 && rays >= pixels.len());
        for px in pixels.iter().step_by(17) {
            let (u, v, d) = k.project(&px.point).unwrap();
            // The hit lies on its own pixel's ray through the pixel centre.
            assert!(
                (u - (px.u as f64 + 0.5)).abs() < 1e-6 && (v - (px.v as f64 + 0.5)).abs() < 1e-6
            );
            let back = k.unproject(u, v, d);
            assert!((back - px.point).norm() < 1e-9);
            // And on the mesh: the object-frame point is on the surface.
            let p_obj = pose.inverse() * px.point;
            let proj = parry3d::query::PointQuery::project_local_point(
                o.trimesh(),
                parry3d::math::Vector::new(p_obj.x as f32, p_obj.y as f32, p_obj.z as f32),
                false,
            );
            let q = Point3::new(proj.point.x, proj.point.y, proj.point.z).cast::<f64>();
            assert!((q - p_obj).norm() < 1e-5);
        }
        // A mesh vertex facing the camera projects to a pixel whose hit is that vertex.
        let v_obj = o.mesh.vertices.iter().map(|v| v.cast::<f64>()).find(|v| {
            let pc = pose * v;
            let (u, vv, _) = k.project(&pc).unwrap();
            pixels
                .iter()
                .any(|px| px.u == u as u32 && px.v == vv as u32 && (px.point - pc).norm() < 2e-3)
        });
        assert!(v_obj.is_some(), "some vertex is seen at its own pixel");
    }

    #[test]
    fn views_hold_only_visible_surface() {
        for (kind, seed) in [
            (ShapeKind::Mug, 2),
            (ShapeKind::Torus, 1),
            (ShapeKind::Union, 5),
            (ShapeKind::Bowl, 3),
        ] {
            let o = obj(kind, seed);
            let pose = look_at(
                &Point3::new(-0.2, 0.3, 0.35),
                &Point3::origin(),
                &Vector3::y(),
            )
            .unwrap();
            let cfg = CameraConfig {
                noise: NoiseModel::none(),
                ..Default::default()
            };
            let view = render_view(&o, &cfg, &pose, 9).unwrap();
            assert_eq!(view.cloud.len(), 1024);
            let eye = pose.inverse().translation.vector;
            let inv = view.view_from_obj().inverse();
            for p in &view.cloud {
                let p_obj = (inv * p.cast::<f64>()).cast::<f32>();
                // Nothing lies between the point and the camera: cast from the point
                // toward the eye (the reverse of the rendering ray).
                let to_eye = eye.cast::<f32>() - p_obj.coords;
                let dist = to_eye.norm();
                let dir = to_eye / dist;
                let start = p_obj + dir * 1e-4;
                assert!(
                    o.cast(&start, &dir, dist).is_none(),
                    "{kind:?}: a point is hidden behind the surface"
                );
            }
        }
    }

    #[test]
    fn views_are_centred_and_deterministic() {
        let o = obj(ShapeKind::Bottle, 4);
        let cfg = CameraConfig::default();
        let a = random_views(&o, &cfg, 3, 11);
        let b = random_views(&o, &cfg, 3, 11);
        assert_eq!(a, b);
        assert_eq!(a.len(), 3);
        for v in &a {
            let mean =
                v.cloud.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / v.cloud.len() as f32;
            assert!(mean.norm() < 1e-5);
            assert!(v.visible_pixels > 100);
        }
        assert_ne!(a[0], a[1]);
    }

    #[test]
    fn rejects_bad_configs() {
        let c = CameraConfig {
            distance: [0.5, 0.1],
            ..Default::default()
        };
        assert!(c.validate().is_err());
        let mut c = CameraConfig::default();
        c.noise.dropout = 1.5;
        assert!(c.validate().is_err());
        let mut c = CameraConfig::default();
        c.intrinsics.fx = -1.0;
        assert!(c.validate().is_err());
        assert!(CameraConfig::default().validate().is_ok());
    }

    #[test]
    fn fused_views_cover_the_outer_surface_only() {
        let o = obj(ShapeKind::Union, 2);
        assert!(o.parts.len() > 1);
        let views = fused_views(&o, 2, 512, 0.0, 9);
        assert_eq!(views.len(), 2);
        assert_eq!(views, fused_views(&o, 2, 512, 0.0, 9), "deterministic");
        for v in &views {
            assert_eq!(v.cloud.len(), 512);
            let obj_from_view = v.view_from_obj().inverse();
            let mean = v
                .cloud
                .iter()
                .fold(Vector3::zeros(), |s, p| s + p.coords.cast::<f64>())
                / v.cloud.len() as f64;
            assert!(mean.norm() < 1e-5, "centred: {mean:?}");
            for p in &v.cloud {
                let q = (obj_from_view * p.cast::<f64>()).cast::<f32>();
                // Never buried: a point inside another part whichever part it lies on
                // is buried (a buried point on part i's surface is inside another part
                // for `except = i`, and, about half the time, also for the others).
                let buried = (0..o.parts.len()).all(|i| o.inside_other_part(&q, Some(i)));
                assert!(!buried, "{q:?} is buried");
            }
        }
        // Different frames per view: the views are random rotations.
        assert_ne!(views[0].cam_from_obj, views[1].cam_from_obj);
    }
}
