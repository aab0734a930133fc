//! Candidate grasps: antipodal sampling on a surface (a mesh, or a cloud with
//! normals), and random poses near the surface as negatives.
//!
//! Antipodal sampling: draw a surface point p with outward normal n, look along -n for
//! the opposite side q within the gripper's opening, keep the pair when both normals
//! lie within the friction cone of the line pq, then build a gripper frame whose
//! closing axis (+x) is pq, with a random roll about it and a stand-off along the
//! approach (+z) that puts the contacts between the finger pads.

use nalgebra::{Point3, Rotation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use capgrasp_models::{Grasp, Gripper};

use crate::mesh::ObjectMesh;

/// Something grasps can be sampled on.
pub trait Surface: Sync {
    /// `n` surface points with outward unit normals.
    fn sample(&self, n: usize, seed: u64) -> Vec<(Point3<f32>, Vector3<f32>)>;
    /// The first point on the far side of the solid from `p` along the unit `dir`
    /// (into the object), within `max_dist`, with its outward normal.
    fn opposite(
        &self,
        p: &Point3<f32>,
        dir: &Vector3<f32>,
        max_dist: f32,
    ) -> Option<(Point3<f32>, Vector3<f32>)>;
    /// Whether the open gripper at `grasp` collides with the surface's object; `None`
    /// when this surface cannot tell.
    fn gripper_collides(&self, _gripper: &Gripper, _grasp: &Grasp) -> Option<bool> {
        None
    }
}

/// The open gripper's palm and finger boxes (centre, half extents) in the gripper frame.
fn gripper_boxes(gripper: &Gripper) -> [([f64; 3], [f64; 3]); 3] {
    let l = gripper.finger_box(1.0, gripper.max_opening);
    let r = gripper.finger_box(-1.0, gripper.max_opening);
    [
        (gripper.palm.center, gripper.palm.half_extents),
        (l.center, l.half_extents),
        (r.center, r.half_extents),
    ]
}

impl Surface for ObjectMesh {
    fn gripper_collides(&self, gripper: &Gripper, grasp: &Grasp) -> Option<bool> {
        use parry3d::math::{Pose, Rotation, Vector};
        let iso = grasp.isometry();
        for (c, h) in gripper_boxes(gripper) {
            let centre = iso * Point3::from(c);
            let q = iso.rotation.quaternion();
            let pose = Pose::from_parts(
                Vector::new(centre.x as f32, centre.y as f32, centre.z as f32),
                Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
            );
            let cuboid =
                parry3d::shape::Cuboid::new(Vector::new(h[0] as f32, h[1] as f32, h[2] as f32));
            let touches =
                parry3d::query::intersection_test(&pose, &cuboid, &Pose::IDENTITY, self.trimesh())
                    .map_or(true, |i| i.intersecting);
            // A box wholly inside the solid has no surface contact: test its centre too.
            if touches || self.contains(&centre.cast::<f32>()) {
                return Some(true);
            }
        }
        Some(false)
    }

    fn sample(&self, n: usize, seed: u64) -> Vec<(Point3<f32>, Vector3<f32>)> {
        let total: f64 = self.parts.iter().map(|p| p.area()).sum();
        if total.is_nan() || total <= 0.0 {
            return Vec::new();
        }
        let mut out = Vec::with_capacity(n);
        // Over-sample parts of a union: points buried in another part are dropped. A
        // union whose parts overlap a lot loses more than the first factor covers, so the
        // factor doubles until n points survive.
        for factor in [1.5, 3.0, 6.0, 12.0] {
            out.clear();
            for (i, part) in self.parts.iter().enumerate() {
                let share = part.area() / total;
                let k = if self.part_count() > 1 {
                    (n as f64 * share * factor).ceil() as usize + 4
                } else {
                    n
                };
                let (pts, nrm) = capgrasp_scan::sample_surface(
                    &part.vertices,
                    &part.triangles,
                    k,
                    crate::seeds::mix(seed, i as u64),
                );
                for (p, m) in pts.into_iter().zip(nrm) {
                    if self.part_count() == 1 || !self.inside_other_part(&p, Some(i)) {
                        out.push((p, m));
                    }
                }
            }
            if out.len() >= n || self.part_count() == 1 {
                break;
            }
        }
        if out.len() > n {
            // Keep a deterministic, unbiased subset.
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for i in 0..n {
                let j = rng.random_range(i..out.len());
                out.swap(i, j);
            }
            out.truncate(n);
        }
        out
    }

    fn opposite(
        &self,
        p: &Point3<f32>,
        dir: &Vector3<f32>,
        max_dist: f32,
    ) -> Option<(Point3<f32>, Vector3<f32>)> {
        let eps = 1e-4f32;
        let mut start = p + dir * eps;
        let mut travelled = eps;
        // Inside a union, walls of other parts are crossed until the ray leaves the solid.
        for _ in 0..8 {
            let hit = self.cast(&start, dir, max_dist - travelled)?;
            travelled += hit.distance;
            let part = self.part_of_triangle(hit.triangle);
            let beyond = hit.point + dir * eps;
            if self.part_count() == 1 || !self.inside_other_part(&beyond, Some(part)) {
                return Some((hit.point, hit.normal));
            }
            start = beyond;
            travelled += eps;
            if travelled >= max_dist {
                return None;
            }
        }
        None
    }
}

/// A point cloud with outward normals (a scan, or a rendered view).
pub struct CloudSurface {
    points: Vec<Point3<f32>>,
    normals: Vec<Vector3<f32>>,
    /// How far from the closing line a point may be to count as the opposite contact.
    pub line_radius: f32,
}

impl CloudSurface {
    /// Points and normals must be the same length; zero normals are dropped.
    pub fn new(points: Vec<Point3<f32>>, normals: Vec<Vector3<f32>>) -> Result<Self, String> {
        if points.len() != normals.len() {
            return Err(format!(
                "{} points but {} normals",
                points.len(),
                normals.len()
            ));
        }
        let (points, normals): (Vec<_>, Vec<_>) = points
            .into_iter()
            .zip(normals)
            .filter_map(|(p, n)| {
                let ok = p.iter().all(|c| c.is_finite());
                n.try_normalize(1e-12).filter(|_| ok).map(|n| (p, n))
            })
            .unzip();
        if points.is_empty() {
            return Err("the cloud has no points with usable normals".into());
        }
        Ok(Self {
            points,
            normals,
            line_radius: 0.003,
        })
    }
}

impl Surface for CloudSurface {
    /// A point of the cloud inside a gripper box is a collision.
    fn gripper_collides(&self, gripper: &Gripper, grasp: &Grasp) -> Option<bool> {
        let inv = grasp.isometry().inverse();
        let boxes = gripper_boxes(gripper);
        Some(self.points.iter().any(|p| {
            let l = inv * p.cast::<f64>();
            boxes
                .iter()
                .any(|(c, h)| (0..3).all(|k| (l[k] - c[k]).abs() <= h[k]))
        }))
    }

    fn sample(&self, n: usize, seed: u64) -> Vec<(Point3<f32>, Vector3<f32>)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let i = rng.random_range(0..self.points.len());
                (self.points[i], self.normals[i])
            })
            .collect()
    }

    fn opposite(
        &self,
        p: &Point3<f32>,
        dir: &Vector3<f32>,
        max_dist: f32,
    ) -> Option<(Point3<f32>, Vector3<f32>)> {
        let r2 = self.line_radius * self.line_radius;
        let mut best: Option<(f32, usize)> = None;
        for (i, (q, m)) in self.points.iter().zip(&self.normals).enumerate() {
            let d = q - p;
            let along = d.dot(dir);
            // Beyond the near wall, facing away from p (the far side's outward normal).
            if along <= 2.0 * self.line_radius || along > max_dist || m.dot(dir) <= 0.0 {
                continue;
            }
            if (d - dir * along).norm_squared() > r2 {
                continue;
            }
            if best.is_none_or(|(b, _)| along < b) {
                best = Some((along, i));
            }
        }
        best.map(|(along, i)| (p + dir * along, self.normals[i]))
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AntipodalConfig {
    /// Half-angle (degrees) of the friction cone both normals must lie in. Default 20.
    pub friction_cone_deg: f64,
    /// Widest object span accepted, as a fraction of the gripper's opening. Default 0.95.
    pub max_width_fraction: f64,
    /// Narrowest span, metres. Default 0.002.
    pub min_width: f64,
    /// Surface points tried per requested grasp before giving up. Default 30.
    pub attempts_per_grasp: usize,
    /// Keeps the contacts this far (m) inside the pads' z range. Default 0.005.
    pub pad_margin: f64,
    /// Hand search: (roll, depth) draws tried per antipodal pair until the open gripper
    /// is collision-free on the surface; pairs without one are dropped. 0 (default)
    /// keeps the first draw without a collision test.
    #[serde(skip_serializing_if = "is_zero")]
    pub collision_free_tries: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl Default for AntipodalConfig {
    fn default() -> Self {
        Self {
            friction_cone_deg: 20.0,
            max_width_fraction: 0.95,
            min_width: 0.002,
            attempts_per_grasp: 30,
            pad_margin: 0.005,
            collision_free_tries: 0,
        }
    }
}

/// An antipodal candidate: the grasp and the two contacts it closes on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AntipodalGrasp {
    pub grasp: Grasp,
    pub contacts: [Point3<f64>; 2],
    /// Distance between the contacts, metres.
    pub width: f64,
}

/// Up to `n` antipodal grasps on `surface` for `gripper`, deterministic for `seed`.
/// Fewer come back when the surface has few antipodal pairs within the opening.
pub fn antipodal_grasps(
    surface: &dyn Surface,
    gripper: &Gripper,
    n: usize,
    seed: u64,
) -> Vec<AntipodalGrasp> {
    antipodal_grasps_with(surface, gripper, n, seed, &AntipodalConfig::default())
}

pub fn antipodal_grasps_with(
    surface: &dyn Surface,
    gripper: &Gripper,
    n: usize,
    seed: u64,
    config: &AntipodalConfig,
) -> Vec<AntipodalGrasp> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cos_cone = config.friction_cone_deg.to_radians().cos() as f32;
    let max_w = (gripper.max_opening * config.max_width_fraction) as f32;
    let (z_lo, z_hi) = pad_depth_range(gripper, config.pad_margin);
    let mut out = Vec::with_capacity(n);
    let budget = n.saturating_mul(config.attempts_per_grasp.max(1));
    let batch = (n * 2).max(64);
    let mut tried = 0;
    while out.len() < n && tried < budget {
        let samples = surface.sample(batch, rng.random());
        if samples.is_empty() {
            break;
        }
        for (p, normal) in samples {
            tried += 1;
            if out.len() >= n || tried > budget {
                break;
            }
            let dir = -normal;
            let Some((q, nq)) = surface.opposite(&p, &dir, max_w) else {
                continue;
            };
            let span = q - p;
            let width = span.norm();
            if (width as f64) < config.min_width {
                continue;
            }
            let axis = span / width;
            // Both contact normals inside the friction cone of the closing line.
            if (-normal).dot(&axis) < cos_cone || nq.dot(&axis) < cos_cone {
                continue;
            }
            let centre = nalgebra::center(&p, &q).cast::<f64>();
            let draw = |rng: &mut ChaCha8Rng| {
                grasp_from_axis(
                    &axis.cast::<f64>(),
                    &centre,
                    rng.random_range(0.0..std::f64::consts::TAU),
                    rng.random_range(z_lo..=z_hi),
                )
            };
            let grasp = if config.collision_free_tries == 0 {
                draw(&mut rng)
            } else {
                let found = (0..config.collision_free_tries)
                    .map(|_| draw(&mut rng))
                    .find(|g| surface.gripper_collides(gripper, g) != Some(true));
                match found {
                    Some(g) => g,
                    None => continue,
                }
            };
            out.push(AntipodalGrasp {
                grasp,
                contacts: [p.cast::<f64>(), q.cast::<f64>()],
                width: width as f64,
            });
        }
    }
    out
}

/// Depths (along the approach, from the hand base) at which a point lies between the pads.
pub fn pad_depth_range(gripper: &Gripper, margin: f64) -> (f64, f64) {
    let (lo, hi) = (gripper.finger.pad_z_min, gripper.finger.pad_z_max);
    let m = margin.min((hi - lo) / 2.0 - 1e-4).max(0.0);
    (lo + m, hi - m)
}

/// The gripper pose closing along `axis` on `centre`, rolled by `roll` about the axis,
/// with `centre` at `depth` along the approach from the hand base.
pub fn grasp_from_axis(axis: &Vector3<f64>, centre: &Point3<f64>, roll: f64, depth: f64) -> Grasp {
    let x = axis.normalize();
    let helper = if x.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let b0 = x.cross(&helper).normalize();
    let b1 = x.cross(&b0);
    let z = b0 * roll.cos() + b1 * roll.sin();
    let y = z.cross(&x);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    let q = UnitQuaternion::from_rotation_matrix(&rot);
    Grasp::new(q, centre.coords - z * depth)
}

/// `n` negatives-rich random poses near the surface: a uniformly random orientation
/// whose pad centre lies within `radius` of a random surface point.
pub fn random_grasps_near(
    surface: &dyn Surface,
    gripper: &Gripper,
    n: usize,
    radius: f64,
    seed: u64,
) -> Vec<Grasp> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pts = surface.sample(n, rng.random());
    let centre_depth = gripper.grasp_center().z;
    pts.iter()
        .map(|(p, _)| {
            let q = random_rotation(&mut rng);
            let off = crate::camera::random_unit(&mut rng) * radius * rng.random::<f64>().cbrt();
            let c = p.cast::<f64>().coords + off;
            Grasp::new(q, c - (q * Vector3::z()) * centre_depth)
        })
        .collect()
}

fn random_rotation(rng: &mut impl Rng) -> UnitQuaternion<f64> {
    // Shoemake: uniform on SO(3).
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    ))
}

/// Unit vector helper for callers that build grasps by hand.
pub fn unit(v: Vector3<f64>) -> Option<Unit<Vector3<f64>>> {
    Unit::try_new(v, 1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural::{self, ShapeKind};

    /// Both contacts lie on the closing axis, between the pads, inside the opening.
    fn check_closes_on_contacts(g: &AntipodalGrasp, gripper: &Gripper) {
        let inv = g.grasp.isometry().inverse();
        let [a, b] = g.contacts.map(|c| inv * c);
        for c in [a, b] {
            assert!(c.y.abs() < 1e-6, "contact off the closing plane: {c:?}");
            assert!(
                c.z >= gripper.finger.pad_z_min - 1e-9 && c.z <= gripper.finger.pad_z_max + 1e-9,
                "contact not between the pads: {c:?}"
            );
            assert!(c.x.abs() <= gripper.max_opening / 2.0 + 1e-9);
        }
        // On opposite sides of the centre plane, at the same depth.
        assert!(a.x * b.x < 0.0 && (a.z - b.z).abs() < 1e-6);
        assert!((a.x - b.x).abs() - g.width < 1e-6);
    }

    #[test]
    fn mesh_candidates_close_on_two_contacts() {
        let gripper = Gripper::franka_panda();
        for kind in [
            ShapeKind::Box,
            ShapeKind::Mug,
            ShapeKind::Union,
            ShapeKind::Torus,
            ShapeKind::Sphere,
        ] {
            let o = ObjectMesh::from_parts(procedural::generate(kind, 7)).unwrap();
            let gs = antipodal_grasps(&o, &gripper, 100, 3);
            assert!(gs.len() >= 50, "{kind:?}: only {} grasps", gs.len());
            for g in &gs {
                check_closes_on_contacts(g, &gripper);
                // Both contacts on the surface: nothing of the object between them and
                // the outside along the closing axis.
                let axis = (g.contacts[1] - g.contacts[0]).normalize().cast::<f32>();
                let outside = g.contacts[0].cast::<f32>() - axis * 1e-3;
                assert!(
                    !o.contains(&outside),
                    "{kind:?}: first contact is not on the outer surface"
                );
                let beyond = g.contacts[1].cast::<f32>() + axis * 1e-3;
                assert!(
                    !o.contains(&beyond),
                    "{kind:?}: second contact is not on the outer surface"
                );
            }
            assert_eq!(gs, antipodal_grasps(&o, &gripper, 100, 3));
        }
    }

    #[test]
    fn hand_search_gives_collision_free_candidates() {
        let gripper = Gripper::franka_panda();
        let o = ObjectMesh::from_parts(procedural::generate(ShapeKind::Mug, 3)).unwrap();
        let plain = antipodal_grasps(&o, &gripper, 100, 2);
        let collide = |gs: &[AntipodalGrasp]| {
            gs.iter()
                .filter(|g| o.gripper_collides(&gripper, &g.grasp) == Some(true))
                .count()
        };
        assert!(collide(&plain) > 0, "some unsearched candidates collide");
        let cfg = AntipodalConfig {
            collision_free_tries: 8,
            ..Default::default()
        };
        let free = antipodal_grasps_with(&o, &gripper, 100, 2, &cfg);
        assert!(free.len() >= 50);
        assert_eq!(collide(&free), 0);
        for g in &free {
            check_closes_on_contacts(g, &gripper);
        }
        // The cloud version agrees that a grasp through the object collides.
        let (p, n) = capgrasp_scan::sample_surface(&o.mesh.vertices, &o.mesh.triangles, 4000, 1);
        let cloud = CloudSurface::new(p, n).unwrap();
        let (c, _) = o.bounding_sphere();
        let through = Grasp::new(
            nalgebra::UnitQuaternion::identity(),
            c.cast::<f64>().coords - Vector3::new(0.0, 0.0, 0.02),
        );
        assert_eq!(cloud.gripper_collides(&gripper, &through), Some(true));
        assert_eq!(o.gripper_collides(&gripper, &through), Some(true));
    }

    #[test]
    fn box_candidates_are_exactly_antipodal() {
        let gripper = Gripper::franka_panda();
        let o = ObjectMesh::single(procedural::cuboid(Vector3::new(0.02, 0.05, 0.06))).unwrap();
        let gs = antipodal_grasps(&o, &gripper, 50, 1);
        assert!(!gs.is_empty());
        for g in &gs {
            // Only the 4 cm span fits the gripper: the closing axis is x.
            assert!((g.width - 0.04).abs() < 1e-4, "width {}", g.width);
            assert!(g.grasp.closing_axis().x.abs() > 0.999);
        }
    }

    #[test]
    fn cloud_candidates_close_on_two_contacts() {
        let gripper = Gripper::franka_panda();
        let o = ObjectMesh::from_parts(procedural::generate(ShapeKind::Cylinder, 2)).unwrap();
        let (p, n) = capgrasp_scan::sample_surface(&o.mesh.vertices, &o.mesh.triangles, 6000, 1);
        let cloud = CloudSurface::new(p, n).unwrap();
        let gs = antipodal_grasps(&cloud, &gripper, 40, 5);
        assert!(gs.len() >= 20, "only {}", gs.len());
        for g in &gs {
            check_closes_on_contacts(g, &gripper);
        }
        assert!(CloudSurface::new(vec![Point3::origin()], vec![]).is_err());
    }

    #[test]
    fn random_negatives_are_near_the_surface() {
        let gripper = Gripper::franka_panda();
        let o = ObjectMesh::from_parts(procedural::generate(ShapeKind::Bottle, 2)).unwrap();
        let gs = random_grasps_near(&o, &gripper, 200, 0.02, 4);
        assert_eq!(gs.len(), 200);
        let (c, r) = o.bounding_sphere();
        for g in &gs {
            let centre = g.transform_point(&gripper.grasp_center()).cast::<f32>();
            assert!((centre - c).norm() <= r + 0.0201);
        }
    }
}
