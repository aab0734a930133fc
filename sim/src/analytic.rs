//! The analytic stage on parry3d: open-gripper collision (surface intersection plus
//! containment), closing to first contact with a ray grid over each pad, and the
//! antipodal friction-cone test.

use std::borrow::Cow;

use capgrasp_models::Gripper;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Vector};
use parry3d::query::{PointQuery, Ray, RayCast};
use parry3d::shape::{Cuboid, TriMesh};

use crate::hand_mesh::ConvexPiece;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::config::{AnalyticConfig, ContactNormal, GripperShape};
use crate::convert;
use crate::mesh::{Environment, ObjectMesh};

/// A part of the open gripper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    Palm,
    /// The finger on the gripper's +x side.
    FingerPlus,
    /// The finger on the gripper's -x side.
    FingerMinus,
}

/// One finger's contact after closing, in the object frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// +1 for the +x finger, -1 for the -x finger.
    pub side: i8,
    /// Mean of the contact patch's ray hits.
    pub point: [f64; 3],
    /// Outward surface normal averaged over the patch.
    pub normal: [f64; 3],
    /// Rays of the pad grid that landed in the patch.
    pub rays: usize,
}

/// What the analytic stage concluded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum AnalyticVerdict {
    /// The open gripper touches (or is inside) the object or the environment.
    Collision { part: Part, environment: bool },
    /// Closing met nothing between the pads.
    Empty,
    /// Both pads touch but the antipodal condition fails at the configured friction.
    NoForceClosure,
    /// Collision-free, both pads touch, antipodal at the configured friction.
    Pass,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnalyticResult {
    pub verdict: AnalyticVerdict,
    pub contacts: Vec<Contact>,
    /// Distance between the pads once both touch, m.
    pub closing_width: Option<f64>,
    /// Smallest friction coefficient at which the contacts are antipodal.
    pub min_mu: Option<f64>,
    /// The smallest value of the configured sweep at which they are (graspnetAPI style).
    pub min_mu_grid: Option<f64>,
    /// Robust friction margin in [0, 1]: mean of max(0, 1 - min_mu / mu) over the grasp
    /// and its perturbed copies (0 where a copy closes on nothing).
    pub quality: f64,
    /// How many of the perturbed copies behind `quality` are antipodal at the
    /// configured friction.
    #[serde(default)]
    pub holding_copies: usize,
    /// The nominal contacts fail the friction test but enough perturbed copies pass
    /// it (see [`AnalyticConfig::settle_min_fraction`]): the verdict is `Pass`.
    #[serde(default)]
    pub settled: bool,
}

impl AnalyticResult {
    pub fn passed(&self) -> bool {
        self.verdict == AnalyticVerdict::Pass
    }

    /// Collision-free and closing on something (the gate in front of physics).
    pub fn closes_on_object(&self) -> bool {
        matches!(
            self.verdict,
            AnalyticVerdict::Pass | AnalyticVerdict::NoForceClosure
        )
    }
}

/// The open gripper's collision boxes and pad ray grids, in the gripper frame (f32).
#[derive(Clone, Debug)]
pub struct HandGeometry {
    /// Each part's box (the broad phase) and, where the gripper has one, its exact
    /// convex piece in the box's frame.
    parts: [(Part, Pose, Cuboid, Option<ConvexPiece>); 3],
    /// Ray origins on the +x pad and the -x pad.
    pads: [Vec<Vector>; 2],
    grid: PadGrid,
    /// A 3 x 3 grid per pad for the perturbed copies behind the robust quality.
    coarse_pads: [Vec<Vector>; 2],
    opening: f32,
}

impl HandGeometry {
    pub fn new(gripper: &Gripper, cfg: &AnalyticConfig) -> Self {
        let m = cfg.collision_margin;
        let cuboid = |b: &capgrasp_models::gripper::BoxShape| {
            let h = b.half_extents;
            (
                Pose::from_translation(Vector::new(
                    b.center[0] as f32,
                    b.center[1] as f32,
                    b.center[2] as f32,
                )),
                Cuboid::new(Vector::new(
                    (h[0] + m).max(1e-4) as f32,
                    (h[1] + m).max(1e-4) as f32,
                    (h[2] + m).max(1e-4) as f32,
                )),
            )
        };
        let opening = gripper.max_opening;
        let (palm_pose, palm) = cuboid(&gripper.palm);
        let (fp_pose, fp) = cuboid(&gripper.finger_box(1.0, opening));
        let (fm_pose, fm) = cuboid(&gripper.finger_box(-1.0, opening));
        let pieces = match cfg.gripper_shape {
            GripperShape::CollisionMesh => crate::hand_mesh::pieces_for(gripper),
            GripperShape::Boxes => None,
        };
        // A piece in its box's frame, dilated by the collision margin (each vertex moved
        // away from the piece's centroid).
        let hull = |points: &[Vector], frame: &Pose| {
            let centroid = points.iter().copied().sum::<Vector>() / points.len() as f32;
            let moved: Vec<Vector> = points
                .iter()
                .map(|p| {
                    let out = (*p - centroid).normalize_or_zero();
                    frame.inverse_transform_point(*p + out * m as f32)
                })
                .collect();
            ConvexPiece::hull(&moved)
        };
        let [palm_hull, fp_hull, fm_hull] = match pieces {
            Some(p) => [
                hull(&p.palm, &palm_pose),
                hull(&p.finger_plus, &fp_pose),
                hull(&p.finger_minus, &fm_pose),
            ],
            None => [None, None, None],
        };
        let f = &gripper.finger;
        let [gy, gz] = cfg.ray_grid;
        let lerp = |a: f64, b: f64, i: usize, n: usize| {
            if n == 1 {
                (a + b) / 2.0
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        };
        // Keep the outermost rays slightly inside the pad so edge-on contacts count.
        let inset_y = f.half_width * 0.9;
        let pad = |side: f64, ny: usize, nz: usize| {
            let mut v = Vec::with_capacity(ny * nz);
            for iz in 0..nz {
                for iy in 0..ny {
                    v.push(Vector::new(
                        (side * opening / 2.0) as f32,
                        lerp(-inset_y, inset_y, iy, ny) as f32,
                        lerp(f.pad_z_min, f.pad_z_max - 0.002, iz, nz) as f32,
                    ));
                }
            }
            v
        };
        Self {
            parts: [
                (Part::Palm, palm_pose, palm, palm_hull),
                (Part::FingerPlus, fp_pose, fp, fp_hull),
                (Part::FingerMinus, fm_pose, fm, fm_hull),
            ],
            grid: PadGrid::of(&pad(1.0, gy, gz)),
            coarse_pads: [pad(1.0, 3, 3), pad(-1.0, 3, 3)],
            pads: [pad(1.0, gy, gz), pad(-1.0, gy, gz)],
            opening: opening as f32,
        }
    }
}

fn part_collides(
    mesh: &TriMesh,
    pose: &Pose,
    cuboid: &Cuboid,
    hull: Option<&ConvexPiece>,
    contained: bool,
) -> bool {
    let hit = match hull {
        None => crate::obb::box_hits_trimesh(mesh, pose, cuboid.half_extents),
        // Triangles that touch the box: the exact test against the piece.
        Some(h) => crate::obb::box_hits_trimesh_with(mesh, pose, cuboid.half_extents, |a, b, c| {
            h.intersects_triangle(a, b, c)
        }),
    };
    if hit {
        return true;
    }
    // A surface test misses a box wholly inside the object, or an object wholly
    // inside the box: check one point of each against the other.
    if contained {
        if mesh.contains_local_point(pose.translation) {
            return true;
        }
        if let Some(v) = mesh.vertices().first() {
            let local = pose.inverse_transform_point(*v);
            let inside = match hull {
                Some(h) => h.contains(local),
                None => local.abs().cmplt(cuboid.half_extents).all(),
            };
            if inside {
                return true;
            }
        }
    }
    false
}

/// The open gripper at `pose` against the object and environment.
pub fn collision(
    object: &ObjectMesh,
    environment: Option<&Environment>,
    hand: &HandGeometry,
    pose: &Pose,
) -> Option<AnalyticVerdict> {
    for (part, local, cuboid, hull) in &hand.parts {
        let world = *pose * *local;
        if part_collides(object.trimesh(), &world, cuboid, hull.as_ref(), true) {
            return Some(AnalyticVerdict::Collision {
                part: *part,
                environment: false,
            });
        }
        if let Some(env) = environment
            && part_collides(env.trimesh(), &world, cuboid, hull.as_ref(), false)
        {
            return Some(AnalyticVerdict::Collision {
                part: *part,
                environment: true,
            });
        }
    }
    None
}

/// First contact of each pad when closing; `None` when a side meets nothing.
struct Closing {
    contacts: [Contact; 2],
    /// Distance each pad travels to its first contact.
    travel: [f64; 2],
    width: f64,
}

/// One ray's hit: travel to the surface, the point and the outward normal (object frame).
type Hit = (f32, Vector, Vector);

/// The regular grid of ray origins over a pad, in the gripper frame (both pads share
/// it; they sit at x = +-opening/2). Origins are listed z-major, as in `HandGeometry`.
#[derive(Clone, Debug)]
struct PadGrid {
    y: Vec<f32>,
    z: Vec<f32>,
}

impl PadGrid {
    fn of(origins: &[Vector]) -> Self {
        let mut y: Vec<f32> = origins.iter().map(|o| o.y).collect();
        let mut z: Vec<f32> = origins.iter().map(|o| o.z).collect();
        for v in [&mut y, &mut z] {
            v.sort_by(f32::total_cmp);
            v.dedup();
        }
        Self { y, z }
    }

    /// Indices of the grid values within [lo, hi] (the values are ascending).
    fn range(values: &[f32], lo: f32, hi: f32) -> std::ops::Range<usize> {
        let start = values.partition_point(|v| *v < lo);
        let end = values.partition_point(|v| *v <= hi);
        start..end.max(start)
    }
}

/// Each pad's ray hits, by orthographic rasterisation: the rays are parallel (the
/// closing axis), so instead of one BVH traversal per ray, one traversal collects the
/// triangles in the box between the pads and each is scanned over the grid cells its
/// projection covers. Same hits as casting the rays (`hits_by_rays`), several times
/// faster.
fn hits_by_raster(
    object: &ObjectMesh,
    hand: &HandGeometry,
    grid: &PadGrid,
    pose: &Pose,
    hits: &mut [Vec<Hit>; 2],
) {
    let (ny, nz) = (grid.y.len(), grid.z.len());
    let half_open = hand.opening / 2.0;
    let eps = 1e-5;
    let (y0, y1) = (grid.y[0], grid.y[ny - 1]);
    let (z0, z1) = (grid.z[0], grid.z[nz - 1]);
    let center = Vector::new(0.0, (y0 + y1) / 2.0, (z0 + z1) / 2.0);
    let half = Vector::new(half_open, (y1 - y0) / 2.0 + eps, (z1 - z0) / 2.0 + eps);
    let box_pose = *pose * Pose::from_translation(center);
    // Per cell and pad: nearest travel and the outward normal (gripper frame).
    let mut best = vec![(f32::INFINITY, Vector::ZERO); 2 * ny * nz];
    crate::obb::triangles_near_box(object.trimesh(), &box_pose, half, |a, b, c| {
        let (a, b, c) = (a + center, b + center, c + center);
        // Most triangles near the pads cover no grid point: reject them first.
        let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
        let ys = PadGrid::range(&grid.y, lo.y, hi.y);
        let zs = PadGrid::range(&grid.z, lo.z, hi.z);
        if ys.is_empty() || zs.is_empty() {
            return false;
        }
        // Twice the signed area of the projection on the pad plane (y, z).
        let area = (b.y - a.y) * (c.z - a.z) - (c.y - a.y) * (b.z - a.z);
        if area.abs() < 1e-12 {
            return false;
        }
        let normal = (b - a).cross(c - a).normalize_or_zero();
        for iz in zs {
            let pz = grid.z[iz];
            for iy in ys.clone() {
                let py = grid.y[iy];
                // Barycentric weights of (py, pz) in the projected triangle.
                let wb = ((py - a.y) * (c.z - a.z) - (c.y - a.y) * (pz - a.z)) / area;
                let wc = ((b.y - a.y) * (pz - a.z) - (py - a.y) * (b.z - a.z)) / area;
                let wa = 1.0 - wb - wc;
                let tol = -1e-6;
                if wa < tol || wb < tol || wc < tol {
                    continue;
                }
                let x = wa * a.x + wb * b.x + wc * c.x;
                let cell = iz * ny + iy;
                // The +x pad looks along -x, the -x pad along +x; normals face the pad.
                for (k, t, out) in [
                    (0usize, half_open - x, normal * normal.x.signum()),
                    (1, x + half_open, normal * -normal.x.signum()),
                ] {
                    let slot = &mut best[k * ny * nz + cell];
                    if (0.0..=hand.opening).contains(&t) && t < slot.0 {
                        *slot = (t, out);
                    }
                }
            }
        }
        false
    });
    for (k, side) in [1.0f32, -1.0].into_iter().enumerate() {
        hits[k].clear();
        for iz in 0..nz {
            for iy in 0..ny {
                let (t, n) = best[k * ny * nz + iz * ny + iy];
                if t.is_finite() {
                    let local = Vector::new(side * (half_open - t), grid.y[iy], grid.z[iz]);
                    hits[k].push((t, pose.transform_point(local), pose.rotation * n));
                }
            }
        }
    }
}

/// Each pad's ray hits by casting every ray: cheaper than rasterising for a handful
/// of rays (the 3 x 3 grids of the quality samples), and the reference in tests.
fn hits_by_rays(
    object: &ObjectMesh,
    hand: &HandGeometry,
    pads: &[Vec<Vector>; 2],
    pose: &Pose,
    hits: &mut [Vec<Hit>; 2],
) {
    let mesh = object.trimesh();
    for (k, side) in [1.0f32, -1.0].into_iter().enumerate() {
        let dir = pose.rotation * Vector::new(-side, 0.0, 0.0);
        hits[k].clear();
        for o in &pads[k] {
            let ray = Ray::new(pose.transform_point(*o), dir);
            if let Some(h) = mesh.cast_local_ray_and_get_normal(&ray, hand.opening, true) {
                // Rays start outside, so the hit enters the surface: orient the normal
                // outward (against the ray) whatever the triangle winding.
                let n = if h.normal.dot(dir) > 0.0 {
                    -h.normal
                } else {
                    h.normal
                };
                hits[k].push((h.time_of_impact, ray.point_at(h.time_of_impact), n));
            }
        }
    }
}

/// How a closing finds its hits.
enum Pads<'a> {
    /// The main grid, rasterised.
    Raster(&'a PadGrid),
    /// A few rays, cast one by one.
    Rays(&'a [Vec<Vector>; 2]),
}

/// How a closing turns ray hits into contacts (from [`AnalyticConfig`]).
#[derive(Clone, Copy, Debug)]
struct ClosingRules {
    /// Hits within this distance (m) of the first one form the patch.
    tolerance: f32,
    /// Hits on faces with `cos(normal, closing axis)` below this are grazing.
    grazing_cos: f32,
    /// Cosine of the friction cone's half-angle (`atan(friction)`).
    cone_cos: f32,
    /// See [`AnalyticConfig::min_pressable_fraction`]; above 1: off.
    pressable_fraction: f32,
    normal_mode: ContactNormal,
}

impl ClosingRules {
    fn new(cfg: &AnalyticConfig) -> Self {
        Self {
            tolerance: cfg.contact_tolerance as f32,
            grazing_cos: cfg.grazing_angle_deg.to_radians().cos() as f32,
            cone_cos: cfg.friction.atan().cos() as f32,
            pressable_fraction: cfg.min_pressable_fraction as f32,
            normal_mode: cfg.contact_normal,
        }
    }
}

/// Closes the pads of the open gripper at `pose` to first contact on each side.
fn close(
    object: &ObjectMesh,
    hand: &HandGeometry,
    pads: Pads,
    pose: &Pose,
    rules: &ClosingRules,
) -> Option<Closing> {
    let mut hits = [Vec::new(), Vec::new()];
    match pads {
        Pads::Raster(grid) => hits_by_raster(object, hand, grid, pose, &mut hits),
        Pads::Rays(origins) => hits_by_rays(object, hand, origins, pose, &mut hits),
    }
    contacts_from_hits(hand, &hits, pose, rules)
}

/// The hits of one pad that stop it (`dir`: the pad's motion). A face almost parallel
/// to the pad's motion (grazing) does not stop the pad: the pad slides along it and
/// pushes the object sideways until it meets a face it can press on; such hits count
/// only when the pad meets nothing else. And when most of what the pad meets lies in
/// the friction cone (at least `pressable_fraction` of its hits), the other hits are
/// edges, bevels and side faces that the free object turns off as the pads close:
/// only the pressable hits count.
fn stopping_hits<'a>(hits: &'a [Hit], dir: Vector, rules: &ClosingRules) -> Cow<'a, [Hit]> {
    let align = |h: &Hit| -h.2.dot(dir);
    let only = |min_cos: f32| -> Cow<'a, [Hit]> {
        Cow::Owned(
            hits.iter()
                .copied()
                .filter(|h| align(h) >= min_cos)
                .collect(),
        )
    };
    if rules.pressable_fraction <= 1.0 {
        let pressable = hits.iter().filter(|h| align(h) >= rules.cone_cos).count();
        if pressable == hits.len() {
            return Cow::Borrowed(hits);
        }
        if pressable > 0 && pressable as f32 >= rules.pressable_fraction * hits.len() as f32 {
            return only(rules.cone_cos);
        }
    }
    let grazing = hits.iter().filter(|h| align(h) < rules.grazing_cos).count();
    if grazing == 0 || grazing == hits.len() {
        Cow::Borrowed(hits)
    } else {
        only(rules.grazing_cos)
    }
}

/// Each pad's contact from its hits: the first hit that stops it, and the patch of
/// stopping hits within `tolerance` of it. `None` when a pad meets nothing.
fn contacts_from_hits(
    hand: &HandGeometry,
    hits: &[Vec<Hit>; 2],
    pose: &Pose,
    rules: &ClosingRules,
) -> Option<Closing> {
    let (tolerance, normal_mode) = (rules.tolerance, rules.normal_mode);
    let mut out: [Option<Contact>; 2] = [None, None];
    let mut dist = [0.0f32; 2];
    for (k, side) in [1.0f32, -1.0].into_iter().enumerate() {
        let dir = pose.rotation * Vector::new(-side, 0.0, 0.0);
        let stopping = stopping_hits(&hits[k], dir, rules);
        let hits = &*stopping;
        let first = hits.iter().map(|h| h.0).fold(f32::INFINITY, f32::min);
        if !first.is_finite() {
            return None;
        }
        let (mut p, mut n, mut count) = (Vector::ZERO, Vector::ZERO, 0usize);
        let mut best = (f32::NEG_INFINITY, -dir);
        for h in hits.iter().filter(|h| h.0 <= first + tolerance) {
            p += h.1;
            n += h.2;
            count += 1;
            let align = -h.2.dot(dir);
            if align > best.0 {
                best = (align, h.2);
            }
        }
        p /= count as f32;
        let n = match normal_mode {
            ContactNormal::Mean => n.normalize_or(-dir),
            ContactNormal::Best => best.1,
        };
        dist[k] = first;
        out[k] = Some(Contact {
            side: side as i8,
            point: [p.x as f64, p.y as f64, p.z as f64],
            normal: [n.x as f64, n.y as f64, n.z as f64],
            rays: count,
        });
    }
    let width = (hand.opening - dist[0] - dist[1]) as f64;
    Some(Closing {
        contacts: [out[0]?, out[1]?],
        travel: [dist[0] as f64, dist[1] as f64],
        width,
    })
}

/// One pad ray hit for diagnostics (gripper frame): travel, the ray's (y, z) on the
/// pad, the outward surface normal.
pub type PadHit = (f64, [f64; 2], [f64; 3]);

/// Diagnostics: every ray hit of the main pad grids for the open gripper at `grasp`
/// (object frame), per pad (+x pad first), in the gripper frame: travel to the hit,
/// the ray's (y, z) on the pad and the outward surface normal.
#[doc(hidden)]
pub fn pad_hits(
    object: &ObjectMesh,
    hand: &HandGeometry,
    grasp: &Isometry3<f64>,
) -> [Vec<PadHit>; 2] {
    let pose = convert::pose(grasp);
    let mut hits = [Vec::new(), Vec::new()];
    hits_by_raster(object, hand, &hand.grid, &pose, &mut hits);
    hits.map(|pad| {
        pad.iter()
            .map(|(t, p, n)| {
                let p = pose.inverse_transform_point(*p);
                let n = pose.rotation.inverse() * *n;
                (
                    *t as f64,
                    [p.y as f64, p.z as f64],
                    [n.x as f64, n.y as f64, n.z as f64],
                )
            })
            .collect()
    })
}

/// Smallest mu for which two pad contacts hold the object: each flat pad pushes along
/// the closing axis, so the closing axis must lie in both friction cones. (graspnetAPI /
/// Dex-Net test the line between point contacts; with pads the contacts of one grasp
/// sit at different heights of the pad and that line is not the squeeze direction.)
pub fn antipodal_min_mu(plus: &Contact, minus: &Contact, closing_axis: &Vector3<f64>) -> f64 {
    let u = closing_axis.normalize();
    let np = Vector3::from(plus.normal);
    let nm = Vector3::from(minus.normal);
    // The + pad touches a surface facing +x, the - pad one facing -x.
    let cos = np.dot(&u).min(-nm.dot(&u)).clamp(-1.0, 1.0);
    if cos <= 1e-9 {
        return f64::INFINITY;
    }
    cos.acos().tan()
}

/// Runs the whole analytic stage for one grasp (pose of the gripper in the object frame).
pub fn analyze(
    object: &ObjectMesh,
    environment: Option<&Environment>,
    hand: &HandGeometry,
    cfg: &AnalyticConfig,
    grasp: &Isometry3<f64>,
    seed: u64,
) -> AnalyticResult {
    let pose = convert::pose(grasp);
    let mut result = AnalyticResult {
        verdict: AnalyticVerdict::Empty,
        contacts: Vec::new(),
        closing_width: None,
        min_mu: None,
        min_mu_grid: None,
        quality: 0.0,
        holding_copies: 0,
        settled: false,
    };
    if let Some(v) = collision(object, environment, hand, &pose) {
        result.verdict = v;
        return result;
    }
    let rules = ClosingRules::new(cfg);
    let Some(closing) = close(object, hand, Pads::Raster(&hand.grid), &pose, &rules) else {
        return result;
    };
    // The object fills the opening (the pads' travels add up to less than twice the
    // clearance): it touches the open fingers, unless it lies flat against both pads.
    let patch = closing.contacts[0].rays.min(closing.contacts[1].rays);
    // ... and lies across the middle of both pads: a patch off to a pad's side rests
    // on the finger's edge, which pushes the object out as the open fingers' edges do.
    let centred = closing.contacts.iter().all(|c| {
        let local = grasp.inverse_transform_point(&Point3::from(c.point));
        local.y.abs() <= cfg.filled_opening_max_offset
    });
    let broad = patch as f64 >= (cfg.filled_opening_min_patch * hand.pads[0].len() as f64).ceil()
        && cfg.filled_opening_min_patch <= 1.0
        && centred;
    if closing.travel[0] + closing.travel[1] < 2.0 * cfg.min_pad_clearance && !broad {
        let k = if closing.travel[0] <= closing.travel[1] {
            0
        } else {
            1
        };
        let part = if k == 0 {
            Part::FingerPlus
        } else {
            Part::FingerMinus
        };
        result.verdict = AnalyticVerdict::Collision {
            part,
            environment: false,
        };
        return result;
    }
    if closing.width < cfg.min_closing_width {
        return result;
    }
    let axis = grasp.rotation * Vector3::x();
    let mu = antipodal_min_mu(&closing.contacts[0], &closing.contacts[1], &axis);
    result.contacts = closing.contacts.to_vec();
    result.closing_width = Some(closing.width);
    result.min_mu = mu.is_finite().then_some(mu);
    result.min_mu_grid = cfg.mu_sweep.iter().copied().find(|&m| m >= mu);
    result.verdict = if mu <= cfg.friction {
        AnalyticVerdict::Pass
    } else {
        AnalyticVerdict::NoForceClosure
    };
    let margin = |mu: f64| (1.0 - mu / cfg.friction).max(0.0);
    let mut total = margin(mu);
    if cfg.quality_samples > 0 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pos = Normal::new(0.0, 0.002).expect("valid sigma");
        let rot = Normal::new(0.0, 3f64.to_radians()).expect("valid sigma");
        for _ in 0..cfg.quality_samples {
            let dt = Vector3::new(
                pos.sample(&mut rng),
                pos.sample(&mut rng),
                pos.sample(&mut rng),
            );
            let dr = Vector3::new(
                rot.sample(&mut rng),
                rot.sample(&mut rng),
                rot.sample(&mut rng),
            );
            let center = Vector3::new(0.0, 0.0, (cfg_pad_center(hand)) as f64);
            // Perturb about the grasp centre, not the hand base, so rotations do not
            // sweep the pads centimetres away.
            let local =
                Isometry3::from_parts(
                    Translation3::from(dt + center),
                    UnitQuaternion::from_scaled_axis(dr),
                ) * Isometry3::from_parts(Translation3::from(-center), UnitQuaternion::identity());
            let p = convert::pose(&(grasp * local));
            if let Some(c) = close(object, hand, Pads::Rays(&hand.coarse_pads), &p, &rules) {
                let axis = (grasp * local).rotation * Vector3::x();
                let mu = antipodal_min_mu(&c.contacts[0], &c.contacts[1], &axis);
                total += margin(mu);
                if mu <= cfg.friction {
                    result.holding_copies += 1;
                }
            }
        }
    }
    result.quality = total / (cfg.quality_samples + 1) as f64;
    // A free-floating object is pushed and turned by the first pad until the second
    // one arrives: contacts that just miss the friction cone settle into force closure
    // when nearby poses of the hand reach it.
    let needed = (cfg.settle_min_fraction * cfg.quality_samples as f64)
        .ceil()
        .max(1.0);
    if result.verdict == AnalyticVerdict::NoForceClosure
        && cfg.settle_min_fraction <= 1.0
        && result.holding_copies as f64 >= needed
    {
        result.verdict = AnalyticVerdict::Pass;
        result.settled = true;
    }
    result
}

fn cfg_pad_center(hand: &HandGeometry) -> f32 {
    let pad = &hand.pads[0];
    let (lo, hi) = pad
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v.z), hi.max(v.z))
        });
    (lo + hi) / 2.0
}

/// The grasp centre (between the pads) of a grasp, object frame: handy for reports.
pub fn grasp_center(gripper: &Gripper, grasp: &Isometry3<f64>) -> Point3<f64> {
    grasp * gripper.grasp_center()
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::math::Rotation;

    /// Rasterised closing finds the same hits as casting every ray.
    #[test]
    fn raster_hits_match_ray_casts() {
        let gripper = Gripper::franka_panda();
        let hand = HandGeometry::new(&gripper, &AnalyticConfig::default());
        let objects = [
            ObjectMesh::sphere(Point3::new(0.0, 0.0, 0.09), 0.03, 16, 24).unwrap(),
            ObjectMesh::cuboid(
                Point3::new(0.005, 0.0, 0.1),
                Vector3::new(0.02, 0.03, 0.015),
            )
            .unwrap(),
        ];
        let (mut a, mut b) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
        let (mut compared, mut differ) = (0usize, 0usize);
        for obj in &objects {
            for i in 0..200 {
                let f = i as f32;
                let pose = Pose::from_parts(
                    Vector::new((f * 0.37).sin(), (f * 0.61).cos(), (f * 0.23).sin()) * 0.01,
                    Rotation::from_scaled_axis(
                        Vector::new(f.sin(), (f * 1.3).cos(), (f * 0.7).sin()) * 0.3,
                    ),
                );
                hits_by_raster(obj, &hand, &hand.grid, &pose, &mut a);
                hits_by_rays(obj, &hand, &hand.pads, &pose, &mut b);
                for k in 0..2 {
                    compared += b[k].len().max(a[k].len());
                    if a[k].len() != b[k].len() {
                        differ += a[k].len().abs_diff(b[k].len());
                        continue;
                    }
                    for (x, y) in a[k].iter().zip(&b[k]) {
                        if (x.0 - y.0).abs() > 1e-4
                            || (x.1 - y.1).length() > 1e-4
                            || x.2.dot(y.2) < 0.999
                        {
                            differ += 1;
                        }
                    }
                }
            }
        }
        assert!(compared > 5000, "{compared}");
        // Rays through a shared edge or vertex may go either way.
        assert!(
            differ * 500 < compared,
            "{differ} of {compared} hits differ"
        );
    }
}
