//! Seeded procedural objects at graspable sizes (2-15 cm): primitives, revolved
//! profiles (bowls, mugs with handles, bottles), random convex hulls and unions.
//!
//! Every part is a closed, outward-oriented triangle mesh in metres, centred on its
//! bounding box. The same `(kind, seed)` always gives the same object for a given
//! [`GENERATOR_VERSION`]; bump the version when the output changes.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::mesh::Mesh;

/// Changes whenever the same seed would give a different object.
pub const GENERATOR_VERSION: u32 = 2;

/// Segments around the axis of revolved shapes.
const SEGMENTS: usize = 32;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    Box,
    Cylinder,
    Sphere,
    Capsule,
    Cone,
    Torus,
    Bowl,
    Mug,
    Bottle,
    ConvexHull,
    Union,
}

impl ShapeKind {
    pub const ALL: [ShapeKind; 11] = [
        ShapeKind::Box,
        ShapeKind::Cylinder,
        ShapeKind::Sphere,
        ShapeKind::Capsule,
        ShapeKind::Cone,
        ShapeKind::Torus,
        ShapeKind::Bowl,
        ShapeKind::Mug,
        ShapeKind::Bottle,
        ShapeKind::ConvexHull,
        ShapeKind::Union,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Box => "box",
            ShapeKind::Cylinder => "cylinder",
            ShapeKind::Sphere => "sphere",
            ShapeKind::Capsule => "capsule",
            ShapeKind::Cone => "cone",
            ShapeKind::Torus => "torus",
            ShapeKind::Bowl => "bowl",
            ShapeKind::Mug => "mug",
            ShapeKind::Bottle => "bottle",
            ShapeKind::ConvexHull => "convex_hull",
            ShapeKind::Union => "union",
        }
    }
}

/// The kind drawn for procedural object number `index` of a run: the kinds in turn,
/// so any run of 11 consecutive objects holds every kind once.
pub fn kind_for_index(index: usize) -> ShapeKind {
    ShapeKind::ALL[index % ShapeKind::ALL.len()]
}

/// The closed parts of a procedural object of `kind`, drawn from `seed`.
pub fn generate(kind: ShapeKind, seed: u64) -> Vec<Mesh> {
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed ^ 0x005e_ed0b_1ec7_u64.wrapping_mul(kind as u64 + 1));
    let mut parts = match kind {
        ShapeKind::Box => vec![random_box(&mut rng)],
        ShapeKind::Cylinder => vec![random_cylinder(&mut rng)],
        ShapeKind::Sphere => vec![sphere(rng.random_range(0.01..0.037))],
        ShapeKind::Capsule => vec![capsule(
            rng.random_range(0.01..0.035),
            rng.random_range(0.005..0.04),
        )],
        ShapeKind::Cone => vec![cone(
            rng.random_range(0.015..0.038),
            rng.random_range(0.03..0.14),
        )],
        ShapeKind::Torus => {
            let big = rng.random_range(0.025..0.05);
            vec![torus(
                big,
                rng.random_range(0.006..(0.02f64).min(big * 0.5)),
            )]
        }
        ShapeKind::Bowl => vec![random_bowl(&mut rng)],
        ShapeKind::Mug => random_mug(&mut rng),
        ShapeKind::Bottle => vec![random_bottle(&mut rng)],
        ShapeKind::ConvexHull => vec![random_hull(&mut rng)],
        ShapeKind::Union => random_union(&mut rng),
    };
    centre_parts(&mut parts);
    parts
}

fn centre_parts(parts: &mut [Mesh]) {
    let mut all = Mesh::default();
    for p in parts.iter() {
        all.append(p);
    }
    let (lo, hi) = all.bounds();
    let c = nalgebra::center(&lo, &hi).coords.cast::<f64>();
    let iso = Isometry3::from_parts(Translation3::from(-c), UnitQuaternion::identity());
    for p in parts.iter_mut() {
        *p = p.transformed(&iso, 1.0);
    }
}

fn random_box(rng: &mut ChaCha8Rng) -> Mesh {
    // One side always fits the gripper's 8 cm opening.
    let a = rng.random_range(0.02..0.07);
    let b = rng.random_range(0.02..0.12);
    let c = rng.random_range(0.02..0.15);
    cuboid(Vector3::new(a, b, c) / 2.0)
}

fn random_cylinder(rng: &mut ChaCha8Rng) -> Mesh {
    cylinder(rng.random_range(0.01..0.037), rng.random_range(0.02..0.15))
}

/// An axis-aligned box with the given half extents, centred at the origin.
pub fn cuboid(h: Vector3<f64>) -> Mesh {
    let v: Vec<Point3<f32>> = (0..8)
        .map(|i| {
            let s = |bit: usize| if i & bit != 0 { 1.0 } else { -1.0 };
            Point3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z).cast::<f32>()
        })
        .collect();
    // Faces as quads (counter-clockwise from outside), split into triangles.
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    let mut m = Mesh {
        vertices: v,
        triangles,
    };
    m.orient_outward();
    m
}

/// A surface of revolution about z from a profile of (radius, z) points. With
/// `closed_loop` the profile is a loop (a torus); otherwise its first and last points
/// must lie on the axis (radius 0) and become the poles.
pub fn revolve(profile: &[(f64, f64)], closed_loop: bool) -> Mesh {
    let mut vertices: Vec<Point3<f32>> = Vec::new();
    let mut triangles = Vec::new();
    let ring = |vertices: &mut Vec<Point3<f32>>, r: f64, z: f64| -> u32 {
        let start = vertices.len() as u32;
        for j in 0..SEGMENTS {
            let a = TAU * j as f64 / SEGMENTS as f64;
            vertices.push(Point3::new(r * a.cos(), r * a.sin(), z).cast::<f32>());
        }
        start
    };
    let seg = SEGMENTS as u32;
    let join = |triangles: &mut Vec<[u32; 3]>, a: u32, b: u32| {
        for j in 0..seg {
            let k = (j + 1) % seg;
            triangles.push([a + j, a + k, b + k]);
            triangles.push([a + j, b + k, b + j]);
        }
    };
    if closed_loop {
        let rings: Vec<u32> = profile
            .iter()
            .map(|&(r, z)| ring(&mut vertices, r, z))
            .collect();
        for i in 0..rings.len() {
            join(&mut triangles, rings[i], rings[(i + 1) % rings.len()]);
        }
    } else {
        let n = profile.len();
        let (r0, z0) = profile[0];
        let (rn, zn) = profile[n - 1];
        debug_assert!(
            r0 == 0.0 && rn == 0.0,
            "open profiles start and end on the axis"
        );
        vertices.push(Point3::new(0.0, 0.0, z0 as f32));
        let rings: Vec<u32> = profile[1..n - 1]
            .iter()
            .map(|&(r, z)| ring(&mut vertices, r, z))
            .collect();
        let top = vertices.len() as u32;
        vertices.push(Point3::new(0.0, 0.0, zn as f32));
        for j in 0..seg {
            triangles.push([0, rings[0] + (j + 1) % seg, rings[0] + j]);
        }
        for w in rings.windows(2) {
            join(&mut triangles, w[0], w[1]);
        }
        let last = *rings.last().expect("profile has an interior point");
        for j in 0..seg {
            triangles.push([top, last + j, last + (j + 1) % seg]);
        }
    }
    let mut m = Mesh {
        vertices,
        triangles,
    };
    m.orient_outward();
    m
}

pub fn cylinder(r: f64, h: f64) -> Mesh {
    revolve(&[(0.0, 0.0), (r, 0.0), (r, h), (0.0, h)], false)
}

pub fn cone(r: f64, h: f64) -> Mesh {
    revolve(&[(0.0, 0.0), (r, 0.0), (0.0, h)], false)
}

fn arc(
    out: &mut Vec<(f64, f64)>,
    centre: (f64, f64),
    radius: f64,
    from: f64,
    to: f64,
    steps: usize,
) {
    for i in 0..=steps {
        let a = from + (to - from) * i as f64 / steps as f64;
        out.push((centre.0 + radius * a.cos(), centre.1 + radius * a.sin()));
    }
}

pub fn sphere(r: f64) -> Mesh {
    let mut p = Vec::new();
    arc(&mut p, (0.0, 0.0), r, -FRAC_PI_2, FRAC_PI_2, 16);
    p[0].0 = 0.0;
    p[16].0 = 0.0;
    revolve(&p, false)
}

/// Radius `r`, cylindrical part of length `2 * half_len` along z.
pub fn capsule(r: f64, half_len: f64) -> Mesh {
    let mut p = Vec::new();
    arc(&mut p, (0.0, -half_len), r, -FRAC_PI_2, 0.0, 8);
    arc(&mut p, (0.0, half_len), r, 0.0, FRAC_PI_2, 8);
    p[0].0 = 0.0;
    let n = p.len() - 1;
    p[n].0 = 0.0;
    revolve(&p, false)
}

pub fn torus(big: f64, small: f64) -> Mesh {
    let mut p = Vec::new();
    arc(&mut p, (big, 0.0), small, 0.0, TAU, 20);
    p.pop(); // The loop closes itself.
    revolve(&p, true)
}

fn random_bowl(rng: &mut ChaCha8Rng) -> Mesh {
    let top = rng.random_range(0.04..0.075);
    let base = top * rng.random_range(0.35..0.6);
    let h = rng.random_range(0.03..0.07);
    let t = rng.random_range(0.003..0.007);
    let steps = 10;
    let mut p = vec![(0.0, 0.0)];
    for i in 0..=steps {
        let a = FRAC_PI_2 * i as f64 / steps as f64;
        p.push((base + (top - base) * a.sin(), h * (1.0 - a.cos())));
    }
    // Inner wall: the outer curve moved inward by the wall thickness, back down.
    for i in (0..=steps).rev() {
        let a = FRAC_PI_2 * i as f64 / steps as f64;
        let z = (h * (1.0 - a.cos()) + t).min(h);
        p.push((base + (top - base) * a.sin() - t, z));
    }
    p.push((0.0, t));
    revolve(&p, false)
}

fn random_mug(rng: &mut ChaCha8Rng) -> Vec<Mesh> {
    let r = rng.random_range(0.026..0.039);
    let h = rng.random_range(0.07..0.12);
    let t = rng.random_range(0.003..0.006);
    let body = revolve(
        &[
            (0.0, 0.0),
            (r, 0.0),
            (r, h),
            (r - t, h),
            (r - t, t),
            (0.0, t),
        ],
        false,
    );
    let tube = rng.random_range(0.004..0.0065);
    let half_height = rng.random_range(0.02..(h / 2.0 - tube - 0.008));
    let reach = rng.random_range(0.018..0.03);
    let handle = handle_tube(r - t / 2.0, r, h / 2.0, half_height, reach, tube);
    vec![body, handle]
}

/// A "C" handle in the x-z plane: from the wall mid-plane at `x_in` out to `x_wall`,
/// a half ellipse reaching `reach` beyond the wall, and back, swept with a circle of
/// radius `tube`. Its capped ends sit inside the mug's wall.
fn handle_tube(x_in: f64, x_wall: f64, zc: f64, half_height: f64, reach: f64, tube: f64) -> Mesh {
    let mut path = vec![Point3::new(x_in, 0.0, zc - half_height)];
    let steps = 16;
    for i in 0..=steps {
        let a = -FRAC_PI_2 + PI * i as f64 / steps as f64;
        path.push(Point3::new(
            x_wall + reach * a.cos(),
            0.0,
            zc + half_height * a.sin(),
        ));
    }
    path.push(Point3::new(x_in, 0.0, zc + half_height));
    sweep_circle(&path, tube)
}

/// A tube of radius `r` along a path in the x-z plane, with flat end caps.
fn sweep_circle(path: &[Point3<f64>], r: f64) -> Mesh {
    let ring_n = 12u32;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    let n = path.len();
    for i in 0..n {
        let prev = path[i.saturating_sub(1)];
        let next = path[(i + 1).min(n - 1)];
        let tangent = (next - prev).normalize();
        let side = Vector3::y();
        let normal = side.cross(&tangent);
        for j in 0..ring_n {
            let a = TAU * j as f64 / ring_n as f64;
            vertices.push((path[i] + (normal * a.cos() + side * a.sin()) * r).cast::<f32>());
        }
    }
    for i in 0..n as u32 - 1 {
        let (a, b) = (i * ring_n, (i + 1) * ring_n);
        for j in 0..ring_n {
            let k = (j + 1) % ring_n;
            triangles.push([a + j, a + k, b + k]);
            triangles.push([a + j, b + k, b + j]);
        }
    }
    let first = vertices.len() as u32;
    vertices.push(path[0].cast::<f32>());
    let last = vertices.len() as u32;
    vertices.push(path[n - 1].cast::<f32>());
    let end = (n as u32 - 1) * ring_n;
    for j in 0..ring_n {
        let k = (j + 1) % ring_n;
        triangles.push([first, k, j]);
        triangles.push([last, end + j, end + k]);
    }
    let mut m = Mesh {
        vertices,
        triangles,
    };
    m.orient_outward();
    m
}

fn random_bottle(rng: &mut ChaCha8Rng) -> Mesh {
    let r = rng.random_range(0.018..0.037);
    let body = rng.random_range(0.06..0.1);
    let shoulder = rng.random_range(0.01..0.025);
    let neck_r = r * rng.random_range(0.3..0.5);
    let neck = rng.random_range(0.012..0.025);
    let mut p = vec![(0.0, 0.0), (r, 0.0), (r, body)];
    for i in 1..=6 {
        let s = i as f64 / 6.0;
        // Smooth shoulder from the body radius down to the neck.
        let w = 0.5 - 0.5 * (PI * s).cos();
        p.push((r + (neck_r - r) * w, body + shoulder * s));
    }
    p.push((neck_r, body + shoulder + neck));
    p.push((0.0, body + shoulder + neck));
    revolve(&p, false)
}

fn random_hull(rng: &mut ChaCha8Rng) -> Mesh {
    let axes = Vector3::new(
        rng.random_range(0.01..0.035),
        rng.random_range(0.012..0.05),
        rng.random_range(0.015..0.07),
    );
    loop {
        let n = rng.random_range(8..30);
        let pts: Vec<parry3d::math::Vector> = (0..n)
            .map(|_| {
                let d = random_unit(rng);
                let s = rng.random_range(0.6f64..1.0);
                let p = d.component_mul(&axes) * s;
                parry3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32)
            })
            .collect();
        if let Ok((v, t)) = parry3d::transformation::try_convex_hull(&pts) {
            let mut m = Mesh {
                vertices: v.iter().map(|p| Point3::new(p.x, p.y, p.z)).collect(),
                triangles: t,
            };
            m.orient_outward();
            if m.check_closed_oriented().is_ok() {
                return m;
            }
        }
    }
}

/// A direction drawn uniformly on the unit sphere.
pub(crate) fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let z: f64 = rng.random_range(-1.0..1.0);
    let a: f64 = rng.random_range(0.0..TAU);
    let s = (1.0 - z * z).sqrt();
    Vector3::new(s * a.cos(), s * a.sin(), z)
}

fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(
        &nalgebra::Unit::new_normalize(random_unit(rng)),
        rng.random_range(0.0..TAU),
    )
}

/// Two or three primitives overlapping: each later one is placed with its centre
/// inside the previous part's bounds so the union is one connected solid.
fn random_union(rng: &mut ChaCha8Rng) -> Vec<Mesh> {
    let count = rng.random_range(2..=3);
    let mut parts: Vec<Mesh> = Vec::new();
    for i in 0..count {
        let part = match rng.random_range(0..5) {
            0 => cuboid(Vector3::new(
                rng.random_range(0.008..0.03),
                rng.random_range(0.008..0.04),
                rng.random_range(0.01..0.05),
            )),
            1 => {
                let (r, h) = (rng.random_range(0.008..0.025), rng.random_range(0.02..0.08));
                cylinder(r, h).transformed(&Isometry3::translation(0.0, 0.0, -h / 2.0), 1.0)
            }
            2 => sphere(rng.random_range(0.01..0.03)),
            3 => capsule(
                rng.random_range(0.008..0.022),
                rng.random_range(0.005..0.03),
            ),
            _ => random_hull(rng),
        };
        let iso = if i == 0 {
            Isometry3::identity()
        } else {
            let (lo, hi) = parts[i - 1].bounds();
            let c = nalgebra::center(&lo, &hi).coords.cast::<f64>();
            let half = (hi - lo).cast::<f64>() * 0.35;
            let offset = Vector3::new(
                rng.random_range(-half.x..=half.x),
                rng.random_range(-half.y..=half.y),
                rng.random_range(-half.z..=half.z),
            );
            Isometry3::from_parts(Translation3::from(c + offset), random_rotation(rng))
        };
        parts.push(part.transformed(&iso, 1.0));
    }
    parts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_closed_outward_and_graspable_sized() {
        for kind in ShapeKind::ALL {
            for seed in 0..12 {
                let parts = generate(kind, seed);
                let mut all = Mesh::default();
                for p in &parts {
                    p.check_closed_oriented()
                        .unwrap_or_else(|e| panic!("{} seed {seed}: {e}", kind.name()));
                    all.append(p);
                }
                let (lo, hi) = all.bounds();
                let ext = hi - lo;
                let (small, big) = (ext.min(), ext.max());
                assert!(
                    (0.02..=0.16).contains(&big),
                    "{} seed {seed}: extent {ext:?}",
                    kind.name()
                );
                assert!(
                    small <= 0.08,
                    "{} seed {seed} does not fit the gripper: {ext:?}",
                    kind.name()
                );
                assert!((nalgebra::center(&lo, &hi).coords.norm()) < 1e-4);
            }
        }
    }

    #[test]
    fn same_seed_same_object_different_seed_different_object() {
        for kind in ShapeKind::ALL {
            assert_eq!(generate(kind, 3), generate(kind, 3));
            assert_ne!(generate(kind, 3), generate(kind, 4), "{}", kind.name());
        }
    }

    #[test]
    fn volumes_match_closed_forms() {
        let c = cylinder(0.03, 0.1);
        let exact = PI * 0.03f64.powi(2) * 0.1;
        // A 32-gon inscribed in the circle has a slightly smaller area.
        let polygon = 0.5 * SEGMENTS as f64 * (TAU / SEGMENTS as f64).sin() * 0.03f64.powi(2) * 0.1;
        assert!((c.signed_volume() - polygon).abs() < 1e-6 * exact);
        let b = cuboid(Vector3::new(0.01, 0.02, 0.03));
        assert!((b.signed_volume() - 0.02 * 0.04 * 0.06).abs() < 1e-9);
    }
}
