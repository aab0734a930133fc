//! Shape families: seeded generators of the objects labs grasp, for training sets that
//! cover them and for generalisation suites that hold whole families out.
//!
//! Each family is a generator with parameters drawn from its seed: boxes and cylinders
//! of every aspect ratio, bottles and revolved profiles, mugs, bowls and cups, plates
//! and sticks near the gripper's limits, L/T/U bars and multi-part compositions,
//! superquadrics, noise-displaced blobs, CPPN-style evolved and metaball morphologies
//! (meshed by marching tetrahedra, [`crate::implicit`]) and tool-like shapes. Every
//! part is a closed, outward-oriented mesh in metres; the object is centred on its
//! bounding box and scaled so that it spans 2-20 cm and its smallest extent fits the
//! gripper's 8 cm opening. The same `(family, seed)` gives the same object for a given
//! [`FAMILIES_VERSION`].

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::implicit::mesh_implicit;
use crate::mesh::Mesh;
use crate::procedural::{self, ShapeKind, random_unit};

/// Changes whenever the same `(family, seed)` would give a different object.
pub const FAMILIES_VERSION: u32 = 1;

/// Cells along the longest side of the grid that meshes implicit families.
const IMPLICIT_RESOLUTION: usize = 36;

/// The smallest extent must fit between the open pads (8 cm) with a margin.
const MAX_GRIP_EXTENT: f64 = 0.076;
const MIN_EXTENT: f64 = 0.02;
const MAX_EXTENT: f64 = 0.20;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    Box,
    Cylinder,
    Sphere,
    Capsule,
    Cone,
    Torus,
    ConvexHull,
    Bottle,
    Vase,
    Mug,
    Bowl,
    Cup,
    Plate,
    Stick,
    LShape,
    TShape,
    UShape,
    MultiPart,
    Superquadric,
    Blob,
    Evolved,
    Metaball,
    Tool,
}

impl Family {
    pub const ALL: [Family; 23] = [
        Family::Box,
        Family::Cylinder,
        Family::Sphere,
        Family::Capsule,
        Family::Cone,
        Family::Torus,
        Family::ConvexHull,
        Family::Bottle,
        Family::Vase,
        Family::Mug,
        Family::Bowl,
        Family::Cup,
        Family::Plate,
        Family::Stick,
        Family::LShape,
        Family::TShape,
        Family::UShape,
        Family::MultiPart,
        Family::Superquadric,
        Family::Blob,
        Family::Evolved,
        Family::Metaball,
        Family::Tool,
    ];

    /// The families the generalisation suite holds out (never trained or tuned on):
    /// a thin-walled open container, a bar composition, a smooth primitive family and
    /// an organic one, each with relatives in training (mugs and bowls, L and U bars,
    /// boxes and blobs, evolved shapes) but not themselves.
    pub const HELD_OUT: [Family; 4] = [
        Family::Cup,
        Family::TShape,
        Family::Superquadric,
        Family::Metaball,
    ];

    /// Every family not in [`Family::HELD_OUT`].
    pub fn training() -> Vec<Family> {
        Family::ALL
            .into_iter()
            .filter(|f| !Family::HELD_OUT.contains(f))
            .collect()
    }

    pub fn name(self) -> &'static str {
        match self {
            Family::Box => "box",
            Family::Cylinder => "cylinder",
            Family::Sphere => "sphere",
            Family::Capsule => "capsule",
            Family::Cone => "cone",
            Family::Torus => "torus",
            Family::ConvexHull => "convex_hull",
            Family::Bottle => "bottle",
            Family::Vase => "vase",
            Family::Mug => "mug",
            Family::Bowl => "bowl",
            Family::Cup => "cup",
            Family::Plate => "plate",
            Family::Stick => "stick",
            Family::LShape => "l_shape",
            Family::TShape => "t_shape",
            Family::UShape => "u_shape",
            Family::MultiPart => "multi_part",
            Family::Superquadric => "superquadric",
            Family::Blob => "blob",
            Family::Evolved => "evolved",
            Family::Metaball => "metaball",
            Family::Tool => "tool",
        }
    }

    pub fn from_name(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The closed parts of this family's object for `seed`, centred and sized (see the
    /// module docs). Parts of compositions overlap; the solid is their union.
    pub fn generate(self, seed: u64) -> Vec<Mesh> {
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ 0xfa41_17e5_u64.wrapping_mul(self as u64 + 0x51));
        let mut parts = self.raw_parts(&mut rng);
        normalise_size(&mut parts);
        parts
    }

    fn raw_parts(self, rng: &mut ChaCha8Rng) -> Vec<Mesh> {
        let from_kind =
            |kind: ShapeKind, rng: &mut ChaCha8Rng| procedural::generate(kind, rng.random());
        match self {
            Family::Box => vec![aspect_box(rng)],
            Family::Cylinder => vec![aspect_cylinder(rng)],
            Family::Sphere => from_kind(ShapeKind::Sphere, rng),
            Family::Capsule => from_kind(ShapeKind::Capsule, rng),
            Family::Cone => from_kind(ShapeKind::Cone, rng),
            Family::Torus => from_kind(ShapeKind::Torus, rng),
            Family::ConvexHull => from_kind(ShapeKind::ConvexHull, rng),
            Family::Bottle => vec![bottle(rng)],
            Family::Vase => vec![vase(rng)],
            Family::Mug => from_kind(ShapeKind::Mug, rng),
            Family::Bowl => from_kind(ShapeKind::Bowl, rng),
            Family::Cup => vec![cup(rng)],
            Family::Plate => vec![plate(rng)],
            Family::Stick => vec![stick(rng)],
            Family::LShape => bars(rng, Letter::L),
            Family::TShape => bars(rng, Letter::T),
            Family::UShape => bars(rng, Letter::U),
            Family::MultiPart => from_kind(ShapeKind::Union, rng),
            Family::Superquadric => superquadric(rng),
            Family::Blob => blob(rng),
            Family::Evolved => evolved(rng),
            Family::Metaball => metaball(rng),
            Family::Tool => tool(rng),
        }
    }
}

fn log_uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo.ln()..hi.ln()).exp()
}

/// The width the gripper closes on: from 2 cm to nearly the full opening.
fn grip_width(rng: &mut ChaCha8Rng) -> f64 {
    rng.random_range(0.02..0.072)
}

/// Centres the parts on their joint bounding box and scales them uniformly into the
/// family contract: largest extent in 2-20 cm, smallest at most [`MAX_GRIP_EXTENT`].
fn normalise_size(parts: &mut [Mesh]) {
    let mut all = Mesh::default();
    for p in parts.iter() {
        all.append(p);
    }
    let (lo, hi) = all.bounds();
    let ext = (hi - lo).cast::<f64>();
    let mut s = 1.0f64;
    if ext.min() * s > MAX_GRIP_EXTENT {
        s = MAX_GRIP_EXTENT / ext.min();
    }
    if ext.max() * s > MAX_EXTENT {
        s = MAX_EXTENT / ext.max();
    }
    if ext.max() * s < MIN_EXTENT {
        s = MIN_EXTENT / ext.max();
    }
    let c = nalgebra::center(&lo, &hi).coords.cast::<f64>();
    for p in parts.iter_mut() {
        let centred = p.transformed(
            &Isometry3::from_parts(Translation3::from(-c), UnitQuaternion::identity()),
            1.0,
        );
        *p = centred.transformed(&Isometry3::identity(), s);
    }
}

fn aspect_box(rng: &mut ChaCha8Rng) -> Mesh {
    let a = grip_width(rng);
    let b = (a * log_uniform(rng, 1.0, 3.5)).min(0.18);
    let c = log_uniform(rng, 0.012, 0.18);
    procedural::cuboid(Vector3::new(a, b, c) / 2.0)
}

/// From discs to rods: the radius fits the opening or the height does.
fn aspect_cylinder(rng: &mut ChaCha8Rng) -> Mesh {
    let r = grip_width(rng) / 2.0 * rng.random_range(0.5..1.25);
    let h = log_uniform(rng, 0.012, 0.18);
    procedural::cylinder(r, h)
}

fn bottle(rng: &mut ChaCha8Rng) -> Mesh {
    let r = grip_width(rng) / 2.0;
    let body = rng.random_range(1.5..4.0) * r;
    let shoulder = rng.random_range(0.2..0.8) * r;
    let neck_r = r * rng.random_range(0.25..0.55);
    let neck = rng.random_range(0.3..0.9) * r;
    let cap = rng.random_bool(0.5);
    let mut p = vec![(0.0, 0.0), (r * 0.92, 0.0), (r, r * 0.08), (r, body)];
    for i in 1..=6 {
        let s = i as f64 / 6.0;
        let w = 0.5 - 0.5 * (PI * s).cos();
        p.push((r + (neck_r - r) * w, body + shoulder * s));
    }
    let top = body + shoulder + neck;
    if cap {
        let cap_r = neck_r * 1.15;
        p.push((neck_r, top - 0.35 * neck));
        p.push((cap_r, top - 0.35 * neck));
        p.push((cap_r, top));
    } else {
        p.push((neck_r, top));
    }
    p.push((0.0, top));
    procedural::revolve(&p, false)
}

/// A random smooth lathe profile: radii at a few heights, cosine-interpolated.
fn vase(rng: &mut ChaCha8Rng) -> Mesh {
    let r_max = grip_width(rng) / 2.0 * 1.3;
    let h = rng.random_range(0.04..0.18);
    let knots: Vec<f64> = (0..rng.random_range(3..=6))
        .map(|_| r_max * rng.random_range(0.3..1.0))
        .collect();
    let steps = 18;
    let mut p = vec![(0.0, 0.0)];
    for i in 0..=steps {
        let s = i as f64 / steps as f64 * (knots.len() - 1) as f64;
        let k = (s.floor() as usize).min(knots.len() - 2);
        let t = s - k as f64;
        let w = 0.5 - 0.5 * (PI * t).cos();
        p.push((
            knots[k] + (knots[k + 1] - knots[k]) * w,
            h * i as f64 / steps as f64,
        ));
    }
    p.push((0.0, h));
    procedural::revolve(&p, false)
}

/// An open tapered container with a thin wall and no handle.
fn cup(rng: &mut ChaCha8Rng) -> Mesh {
    let rt = rng.random_range(0.025..0.045);
    let rb = rt * rng.random_range(0.6..1.0);
    let h = rng.random_range(0.05..0.13);
    let t = rng.random_range(0.002..0.005);
    procedural::revolve(
        &[
            (0.0, 0.0),
            (rb, 0.0),
            (rt, h),
            (rt - t, h),
            (rb - t, t),
            (0.0, t),
        ],
        false,
    )
}

/// Thin discs and slabs: graspable only across their thickness or at the rim.
fn plate(rng: &mut ChaCha8Rng) -> Mesh {
    let thickness = log_uniform(rng, 0.004, 0.018);
    if rng.random_bool(0.5) {
        procedural::cylinder(rng.random_range(0.04..0.09), thickness)
    } else {
        procedural::cuboid(Vector3::new(
            rng.random_range(0.04..0.09),
            rng.random_range(0.06..0.17) / 2.0,
            thickness / 2.0,
        ))
    }
}

/// Long thin rods and bars, down to a few millimetres across.
fn stick(rng: &mut ChaCha8Rng) -> Mesh {
    let width = log_uniform(rng, 0.006, 0.025);
    let length = rng.random_range(0.08..0.2);
    if rng.random_bool(0.5) {
        procedural::cylinder(width / 2.0, length)
    } else {
        procedural::cuboid(Vector3::new(
            width / 2.0,
            width * rng.random_range(0.6..1.6) / 2.0,
            length / 2.0,
        ))
    }
}

#[derive(Clone, Copy)]
enum Letter {
    L,
    T,
    U,
}

/// Rectangular bars joined into an L, T or U, as overlapping closed boxes.
fn bars(rng: &mut ChaCha8Rng, letter: Letter) -> Vec<Mesh> {
    let w = rng.random_range(0.012..0.035);
    let d = rng.random_range(0.012..0.05);
    let long = rng.random_range(0.05..0.14);
    let arm = rng.random_range(0.04..0.11);
    // A bar from `from` to `to` along x or y, cross-section w (in-plane) x d (out of it).
    let bar = |cx: f64, cy: f64, lx: f64, ly: f64| {
        procedural::cuboid(Vector3::new(lx / 2.0, ly / 2.0, d / 2.0))
            .transformed(&Isometry3::translation(cx, cy, 0.0), 1.0)
    };
    match letter {
        Letter::L => vec![
            bar(long / 2.0, w / 2.0, long, w),
            bar(w / 2.0, arm / 2.0, w, arm),
        ],
        Letter::T => vec![
            bar(0.0, arm - w / 2.0, long, w),
            bar(0.0, arm / 2.0, w, arm),
        ],
        Letter::U => vec![
            bar(0.0, w / 2.0, long, w),
            bar(-long / 2.0 + w / 2.0, arm / 2.0, w, arm),
            bar(long / 2.0 - w / 2.0, arm / 2.0, w, arm),
        ],
    }
}

fn implicit(field: &dyn Fn(&Vector3<f64>) -> f64, half: Vector3<f64>) -> Vec<Mesh> {
    match mesh_implicit(field, half, IMPLICIT_RESOLUTION) {
        Some(m) => vec![m],
        // Unreachable for the fields below (their centre is inside); a box keeps the
        // contract if a field ever misses the grid.
        None => vec![procedural::cuboid(half * 0.5)],
    }
}

fn semi_axes(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let a = grip_width(rng) / 2.0;
    Vector3::new(
        a,
        a * log_uniform(rng, 0.6, 2.0),
        a * log_uniform(rng, 0.5, 2.5),
    )
}

/// Superellipsoids, from pinched stars through ellipsoids to rounded boxes.
fn superquadric(rng: &mut ChaCha8Rng) -> Vec<Mesh> {
    let ax = semi_axes(rng);
    let e1 = rng.random_range(0.25..1.6);
    let e2 = rng.random_range(0.25..1.6);
    let f = move |p: &Vector3<f64>| {
        let x = (p.x / ax.x).abs().powf(2.0 / e2);
        let y = (p.y / ax.y).abs().powf(2.0 / e2);
        let z = (p.z / ax.z).abs().powf(2.0 / e1);
        1.0 - ((x + y).powf(e2 / e1) + z)
    };
    implicit(&f, ax * 1.1)
}

/// An ellipsoid whose surface is displaced by a few random low-frequency waves.
fn blob(rng: &mut ChaCha8Rng) -> Vec<Mesh> {
    let ax = semi_axes(rng);
    let amp = rng.random_range(0.05..0.3);
    let waves: Vec<(Vector3<f64>, f64)> = (0..rng.random_range(3..8))
        .map(|_| {
            let dir = random_unit(rng) * rng.random_range(1.5..5.0);
            (dir, rng.random_range(0.0..TAU))
        })
        .collect();
    let f = move |p: &Vector3<f64>| {
        let q = p.component_div(&ax);
        let noise: f64 = waves
            .iter()
            .map(|(w, ph)| (w.dot(&q) + ph).sin())
            .sum::<f64>()
            / (waves.len() as f64).sqrt();
        1.0 - q.norm() + amp * noise
    };
    implicit(&f, ax * (1.2 + amp * 2.0))
}

/// A compositional pattern-producing network: a small random network of periodic,
/// Gaussian and sigmoidal units of (x, y, z, r) added to an ellipsoid. Larger
/// amplitudes give the lobed, holed, asymmetric morphologies of evolved shape sets.
fn evolved(rng: &mut ChaCha8Rng) -> Vec<Mesh> {
    let ax = semi_axes(rng);
    let amp = rng.random_range(0.3..1.1);
    let hidden = rng.random_range(4..9);
    let layer = |rng: &mut ChaCha8Rng, inputs: usize, outputs: usize| -> Vec<(Vec<f64>, f64, u8)> {
        (0..outputs)
            .map(|_| {
                let w = (0..inputs).map(|_| rng.random_range(-3.0..3.0)).collect();
                (w, rng.random_range(-1.0..1.0), rng.random_range(0..4u8))
            })
            .collect()
    };
    let l1 = layer(rng, 4, hidden);
    let l2 = layer(rng, hidden, hidden);
    let out: Vec<f64> = (0..hidden).map(|_| rng.random_range(-1.0..1.0)).collect();
    let act = |kind: u8, x: f64| match kind {
        0 => x.sin(),
        1 => (-x * x).exp() * 2.0 - 1.0,
        2 => x.tanh(),
        _ => x.abs().min(2.0) - 1.0,
    };
    let run = |units: &[(Vec<f64>, f64, u8)], input: &[f64]| -> Vec<f64> {
        units
            .iter()
            .map(|(w, b, k)| act(*k, w.iter().zip(input).map(|(a, x)| a * x).sum::<f64>() + b))
            .collect()
    };
    let f = move |p: &Vector3<f64>| {
        let q = p.component_div(&ax);
        let r = q.norm();
        let h1 = run(&l1, &[q.x, q.y, q.z, r]);
        let h2 = run(&l2, &h1);
        let o =
            (h2.iter().zip(&out).map(|(h, w)| h * w).sum::<f64>() / (hidden as f64).sqrt()).tanh();
        1.0 - r * r + amp * o
    };
    implicit(&f, ax * (1.0 + amp).sqrt() * 1.15)
}

/// Gaussian balls along a random walk, thresholded: smooth organic shapes with necks.
fn metaball(rng: &mut ChaCha8Rng) -> Vec<Mesh> {
    let sigma = rng.random_range(0.008..0.016);
    let mut centres = vec![Vector3::zeros()];
    for _ in 1..rng.random_range(3..8) {
        let prev = *centres.last().expect("one centre");
        centres.push(prev + random_unit(rng) * sigma * rng.random_range(1.0..2.2));
    }
    let weights: Vec<f64> = centres.iter().map(|_| rng.random_range(0.7..1.3)).collect();
    let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
    for c in &centres {
        lo = lo.inf(c);
        hi = hi.sup(c);
    }
    let mid = (lo + hi) / 2.0;
    let half = (hi - lo) / 2.0 + Vector3::repeat(3.0 * sigma);
    let f = move |p: &Vector3<f64>| {
        let q = p + mid;
        let s: f64 = centres
            .iter()
            .zip(&weights)
            .map(|(c, w)| w * (-(q - c).norm_squared() / (2.0 * sigma * sigma)).exp())
            .sum();
        s - 0.45
    };
    implicit(&f, half)
}

/// A handle with a head: hammer, mallet, spatula or screwdriver-like.
fn tool(rng: &mut ChaCha8Rng) -> Vec<Mesh> {
    let r = rng.random_range(0.007..0.017);
    let len = rng.random_range(0.08..0.14);
    let handle = procedural::cylinder(r, len);
    let head = match rng.random_range(0..4) {
        // Hammer: a box across the handle's end.
        0 => {
            let (a, b) = (rng.random_range(0.035..0.09), rng.random_range(0.012..0.03));
            procedural::cuboid(Vector3::new(a / 2.0, b / 2.0, b / 2.0))
                .transformed(&Isometry3::translation(0.0, 0.0, len - b / 3.0), 1.0)
        }
        // Mallet: a cylinder across the end.
        1 => {
            let (hr, hl) = (rng.random_range(0.015..0.03), rng.random_range(0.04..0.09));
            let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
            procedural::cylinder(hr, hl).transformed(
                &Isometry3::from_parts(Translation3::new(-hl / 2.0, 0.0, len + hr * 0.6), rot),
                1.0,
            )
        }
        // Spatula: a thin wide blade continuing the handle.
        2 => {
            let (w, l, t) = (
                rng.random_range(0.03..0.07),
                rng.random_range(0.04..0.08),
                rng.random_range(0.002..0.005),
            );
            procedural::cuboid(Vector3::new(w / 2.0, t / 2.0, l / 2.0)).transformed(
                &Isometry3::translation(0.0, 0.0, len + l / 2.0 - 0.005),
                1.0,
            )
        }
        // Screwdriver: a thin shaft continuing the handle.
        _ => {
            let (sr, sl) = (rng.random_range(0.002..0.004), rng.random_range(0.04..0.09));
            procedural::cylinder(sr, sl)
                .transformed(&Isometry3::translation(0.0, 0.0, len - 0.01), 1.0)
        }
    };
    vec![handle, head]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_family_gives_closed_parts_of_the_requested_size() {
        for family in Family::ALL {
            for seed in 0..8 {
                let parts = family.generate(seed);
                assert!(!parts.is_empty());
                let mut all = Mesh::default();
                for p in &parts {
                    p.check_closed_oriented()
                        .unwrap_or_else(|e| panic!("{} seed {seed}: {e}", family.name()));
                    all.append(p);
                }
                let (lo, hi) = all.bounds();
                let ext = (hi - lo).cast::<f64>();
                let tol = 1e-4;
                assert!(
                    ext.max() >= MIN_EXTENT - tol && ext.max() <= MAX_EXTENT + tol,
                    "{} seed {seed}: extent {ext:?}",
                    family.name()
                );
                assert!(
                    ext.min() <= MAX_GRIP_EXTENT + tol,
                    "{} seed {seed} does not fit the gripper: {ext:?}",
                    family.name()
                );
                let centre = nalgebra::center(&lo, &hi).coords.cast::<f64>();
                assert!(centre.norm() < 1e-4, "{} seed {seed}", family.name());
            }
        }
    }

    #[test]
    fn a_family_is_deterministic_per_seed() {
        for family in Family::ALL {
            assert_eq!(family.generate(5), family.generate(5), "{}", family.name());
            assert_ne!(family.generate(5), family.generate(6), "{}", family.name());
        }
    }

    #[test]
    fn names_round_trip_and_held_out_families_are_not_trained_on() {
        for f in Family::ALL {
            assert_eq!(Family::from_name(f.name()), Some(f));
        }
        let training = Family::training();
        assert_eq!(training.len() + Family::HELD_OUT.len(), Family::ALL.len());
        assert!(Family::HELD_OUT.iter().all(|f| !training.contains(f)));
    }
}
