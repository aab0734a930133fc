//! GoNet's approach bins: they partition the sphere exactly once, a cone picks exactly
//! the bins its cap overlaps (hand-computed cases and a dense brute-force check), and
//! the grasp count is shared among them.

use capgrasp_models::Cone;
use capgrasp_models::conditioning::{ApproachBins, direction_at, yaw_pitch};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};

const BINS: ApproachBins = ApproachBins { yaw: 8, pitch: 4 };

fn random_direction(rng: &mut impl Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if (0.01..1.0).contains(&v.norm_squared()) {
            return v.normalize();
        }
    }
}

/// Region membership from the bounds alone (independent of `bin_of`).
fn in_region(bins: &ApproachBins, bin: usize, v: &Vector3<f64>) -> bool {
    let r = bins.region(bin);
    let (mut yaw, pitch) = yaw_pitch(v);
    if yaw >= std::f64::consts::PI {
        yaw -= std::f64::consts::TAU;
    }
    let top_row = bin / bins.yaw == bins.pitch - 1;
    let pitch_ok = pitch >= r.pitch.0 && (pitch < r.pitch.1 || (top_row && pitch <= r.pitch.1));
    yaw >= r.yaw.0 && yaw < r.yaw.1 && pitch_ok
}

#[test]
fn bins_cover_the_sphere_exactly_once() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for bins in [
        BINS,
        ApproachBins { yaw: 1, pitch: 1 },
        ApproachBins { yaw: 3, pitch: 5 },
        ApproachBins { yaw: 12, pitch: 6 },
    ] {
        let area: f64 = (0..bins.count())
            .map(|b| bins.region(b).solid_angle())
            .sum();
        assert!(
            (area - 4.0 * std::f64::consts::PI).abs() < 1e-9,
            "{bins:?}: {area}"
        );
        let mut dirs: Vec<Vector3<f64>> = (0..4000).map(|_| random_direction(&mut rng)).collect();
        // Poles, the yaw seam and bin edges.
        dirs.extend([
            Vector3::y(),
            -Vector3::y(),
            -Vector3::z(),
            Vector3::new(-0.0, 0.0, -1.0),
            Vector3::z(),
            Vector3::x(),
            direction_at(bins.region(0).yaw.1, bins.region(bins.yaw).pitch.0),
        ]);
        for v in &dirs {
            let owners: Vec<usize> = (0..bins.count())
                .filter(|&b| in_region(&bins, b, v))
                .collect();
            assert_eq!(owners, vec![bins.bin_of(v)], "{bins:?} {v:?}");
        }
    }
}

fn overlapping(axis: Vector3<f64>, deg: f64) -> Vec<usize> {
    BINS.overlapping(&Cone::from_degrees(axis, deg).unwrap())
}

#[test]
fn hand_computed_cones_pick_exactly_their_bins() {
    // 8 x 4: pitch rows [-90,-45) [-45,0) [0,45) [45,90]; yaw bins of 45 degrees from -180.
    // Top-down, 30 degrees: down to pitch -60, the whole bottom row.
    assert_eq!(overlapping(-Vector3::y(), 30.0), (0..8).collect::<Vec<_>>());
    // 50 degrees reaches pitch -40: the two lower rows.
    assert_eq!(
        overlapping(-Vector3::y(), 50.0),
        (0..16).collect::<Vec<_>>()
    );
    // Exactly 45 degrees touches the row edge at pitch -45 (boundary included).
    assert_eq!(
        overlapping(-Vector3::y(), 45.0),
        (0..16).collect::<Vec<_>>()
    );
    // +z is yaw 0 (the edge between yaw bins 3 and 4) and pitch 0 (rows 1 and 2).
    assert_eq!(overlapping(Vector3::z(), 10.0), vec![11, 12, 19, 20]);
    // Inside one bin, far from its edges: yaw 22.5, pitch 22.5 is the centre of bin 20.
    let centre = direction_at(22.5f64.to_radians(), 22.5f64.to_radians());
    assert_eq!(BINS.bin_of(&centre), 20);
    assert_eq!(overlapping(centre, 5.0), vec![20]);
    // The whole sphere.
    assert_eq!(overlapping(Vector3::x(), 180.0).len(), 32);
    // Top pole, 10 degrees: the top row only.
    assert_eq!(
        overlapping(Vector3::y(), 10.0),
        (24..32).collect::<Vec<_>>()
    );
}

#[test]
fn overlap_agrees_with_a_dense_brute_force() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let probe: Vec<Vector3<f64>> = (0..60_000).map(|_| random_direction(&mut rng)).collect();
    for _ in 0..25 {
        let axis = random_direction(&mut rng);
        let deg = rng.random_range(3.0..120.0);
        let cone = Cone::from_degrees(axis, deg).unwrap();
        let picked = BINS.overlapping(&cone);
        // Every bin holding a direction of the cap is picked...
        for v in probe.iter().filter(|v| cone.contains(v)) {
            assert!(picked.contains(&BINS.bin_of(v)), "{axis:?} {deg}");
        }
        // ...and every picked bin comes within a hair of the cap.
        let loose = Cone::from_degrees(axis, deg + 2.0).unwrap();
        for &b in &picked {
            assert!(
                probe
                    .iter()
                    .any(|v| BINS.bin_of(v) == b && loose.contains(v)),
                "bin {b} picked for {axis:?} {deg} but not near it"
            );
        }
    }
}

#[test]
fn the_grasp_count_is_shared_by_overlap() {
    // Symmetric: top-down 30 degrees covers the 8 bottom bins equally.
    let cone = Cone::from_degrees(-Vector3::y(), 30.0).unwrap();
    let split = BINS.split(&cone, 80);
    assert_eq!(split, (0..8).map(|b| (b, 10)).collect::<Vec<_>>());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for n in [1, 7, 200, 201] {
        let cone = Cone::from_degrees(random_direction(&mut rng), 40.0).unwrap();
        let split = BINS.split(&cone, n);
        assert_eq!(split.iter().map(|s| s.1).sum::<usize>(), n);
        assert_eq!(
            split.iter().map(|s| s.0).collect::<Vec<_>>(),
            BINS.overlapping(&cone)
        );
    }
    // Most of a small cone inside one bin gets most of the grasps.
    let centre = direction_at(22.5f64.to_radians(), 22.5f64.to_radians());
    let split = BINS.split(&Cone::from_degrees(centre, 5.0).unwrap(), 50);
    assert_eq!(split, vec![(20, 50)]);
}

#[test]
fn one_hot_rows_mark_their_bin() {
    let row = BINS.one_hot(13);
    assert_eq!(row.len(), 32);
    assert_eq!(row.iter().sum::<f32>(), 1.0);
    assert_eq!(row[13], 1.0);
    assert!(BINS.validate().is_ok());
    assert!(ApproachBins { yaw: 65, pitch: 1 }.validate().is_err());
}
