//! The sampler end to end: the approach-space round trip, constrained refinement that
//! never leaves the cone (property test), and weights that load and reproduce output.

mod common;

use candle_core::Device;
use capgrasp_models::conditioning::PreparedCloud;
use capgrasp_models::feasibility::{CloudFeasibility, FeasibilityConfig};
use capgrasp_models::refine::{
    GraspScorer, RefineConfig, ScoreSmoothing, gradient_ascent, metropolis_hastings,
    metropolis_hastings_with, project_into_cone, smoothed_scores,
};
use capgrasp_models::task::Silent;
use capgrasp_models::weights::{self, build_cvae, build_discriminator};
use capgrasp_models::{ApproachSpace, Cone, RefineMode, Sampler};
use common::*;
use nalgebra::{Unit, Vector3};
use proptest::prelude::*;

fn save_random_weights(dir: &std::path::Path) -> Sampler {
    let dev = Device::Cpu;
    let (cvae, vm_s) = build_cvae(&tiny_cvae(), &dev).unwrap();
    let (disc, vm_d) = build_discriminator(&tiny_discriminator(), &dev).unwrap();
    weights::save_varmap(&vm_s, &dir.join(weights::SAMPLER_WEIGHTS)).unwrap();
    weights::save_varmap(&vm_d, &dir.join(weights::DISCRIMINATOR_WEIGHTS)).unwrap();
    weights::write_json(
        &dir.join(weights::SAMPLER_CONFIG),
        &serde_json::json!({"model": tiny_cvae()}),
    )
    .unwrap();
    weights::write_json(
        &dir.join(weights::DISCRIMINATOR_CONFIG),
        &serde_json::json!({"model": tiny_discriminator()}),
    )
    .unwrap();
    Sampler::new(cvae, disc, dev)
}

#[test]
fn a_top_down_grasp_in_approach_space_lands_in_the_cone() {
    let cloud = box_cloud(Vector3::new(0.4, -0.2, 0.9), 300, 5);
    let prepared = PreparedCloud::new(&tiny_backbone(), &cloud).unwrap();
    for axis in [
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.3, -0.8, 0.1),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, -1.0, 0.0),
        Vector3::new(-1.0, 0.2, 0.0),
    ] {
        let cone = Cone::from_degrees(axis, 10.0).unwrap();
        let space = ApproachSpace::for_cone(&cone);
        // Generated along -y (top-down in approach space), 5 degrees off.
        let dir = Vector3::new(5f64.to_radians().sin(), -5f64.to_radians().cos(), 0.0);
        let g_a = grasp_towards(dir, Vector3::new(0.01, 0.02, 0.0), 0.7);
        let back = prepared.grasp_from_approach(&space, &g_a);
        assert!(cone.contains(&back.approach()), "axis {axis:?}");
        assert!((cone.angle_to(&back.approach()).to_degrees() - 5.0).abs() < 1e-6);
        // Positions come back un-centred: the round trip is exact.
        let again = prepared.grasp_to_approach(&space, &back);
        assert!((again.position - g_a.position).norm() < 1e-9);
    }
}

#[test]
fn weights_load_and_sampling_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let mut in_memory = save_random_weights(dir.path());
    let loaded = Sampler::load(dir.path()).unwrap();
    // The same networks and the same ranking (loaded weights have the feasibility term on).
    in_memory.feasibility = loaded.feasibility.clone();
    let cloud = box_cloud(Vector3::new(0.1, 0.0, 0.5), 500, 6);
    let cone = Cone::from_degrees(Vector3::new(0.0, 0.0, -1.0), 45.0).unwrap();
    let a = loaded
        .sample(&cloud, &cone, 20, RefineMode::None, 42, &Silent)
        .unwrap();
    let b = loaded
        .sample(&cloud, &cone, 20, RefineMode::None, 42, &Silent)
        .unwrap();
    let c = in_memory
        .sample(&cloud, &cone, 20, RefineMode::None, 42, &Silent)
        .unwrap();
    assert_eq!(a.grasps.len(), 20);
    for ((x, y), z) in a.grasps.iter().zip(&b.grasps).zip(&c.grasps) {
        assert_eq!(x.grasp, y.grasp);
        assert_eq!(x.score, y.score);
        assert_eq!(x.grasp, z.grasp);
    }
    let d = loaded
        .sample(&cloud, &cone, 20, RefineMode::None, 43, &Silent)
        .unwrap();
    assert!(
        a.grasps
            .iter()
            .zip(&d.grasps)
            .any(|(x, y)| x.grasp != y.grasp)
    );
    // Constrained refinement keeps everything in the cone even for untrained weights.
    let r = loaded
        .sample(&cloud, &cone, 20, RefineMode::Constrained, 1, &Silent)
        .unwrap();
    assert_eq!(r.kept_ratio, 1.0);
    assert!(
        r.grasps
            .iter()
            .all(|g| g.in_cone && g.cone_angle_deg <= 45.0 + 1e-6)
    );
}

#[test]
fn missing_or_bad_weights_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let e = Sampler::load(dir.path()).err().unwrap().to_string();
    assert!(e.contains("sampler.json"), "{e}");
    save_random_weights(dir.path());
    std::fs::write(
        dir.path().join(weights::DISCRIMINATOR_WEIGHTS),
        b"not safetensors",
    )
    .unwrap();
    assert!(Sampler::load(dir.path()).is_err());
}

#[test]
fn bad_requests_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let s = save_random_weights(dir.path());
    let cone = Cone::from_degrees(Vector3::z(), 30.0).unwrap();
    assert!(
        s.sample(&[], &cone, 10, RefineMode::None, 0, &Silent)
            .is_err()
    );
    let cloud = box_cloud(Vector3::zeros(), 50, 1);
    assert!(
        s.sample(&cloud, &cone, 0, RefineMode::None, 0, &Silent)
            .is_err()
    );
    let mut nan = cloud.clone();
    nan[3].x = f32::NAN;
    assert!(
        s.sample(&nan, &cone, 5, RefineMode::None, 0, &Silent)
            .is_err()
    );
    assert!("sideways".parse::<RefineMode>().is_err());
}

fn unit(v: (f64, f64, f64)) -> Option<Unit<Vector3<f64>>> {
    let v = Vector3::new(v.0, v.1, v.2);
    (v.norm() > 1e-3).then(|| Unit::new_normalize(v))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn constrained_refinement_never_leaves_the_cone(
        axis in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
        half_angle in 3.0f64..120.0,
        starts in prop::collection::vec(((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), -3.0f64..3.0), 4..10),
        seed in 0u64..1000,
    ) {
        let Some(axis) = unit(axis) else { return Ok(()); };
        let cone = Cone::from_degrees(axis.into_inner(), half_angle).unwrap();
        let dev = Device::Cpu;
        let (disc, _vm) = build_discriminator(&tiny_discriminator(), &dev).unwrap();
        let prepared = PreparedCloud::new(&tiny_backbone(), &box_cloud(Vector3::zeros(), 200, seed)).unwrap();
        let scorer = GraspScorer { discriminator: &disc, cloud: &prepared.points, grouping: &prepared.grouping, device: &dev };
        let grasps: Vec<_> = starts.iter().filter_map(|(d, roll)| {
            unit(*d).map(|d| grasp_towards(d.into_inner(), Vector3::new(0.0, 0.0, 0.02), *roll))
        }).collect();
        prop_assume!(!grasps.is_empty());
        let cfg = RefineConfig { mh_steps: 6, gradient_steps: 2, ..RefineConfig::default() };
        let mh = metropolis_hastings(&scorer, &grasps, Some(&cone), &cfg, seed, &Silent).unwrap();
        for r in &mh {
            prop_assert!(cone.contains(&r.grasp.approach()), "MH left the cone: {} deg > {half_angle}", cone.angle_to(&r.grasp.approach()).to_degrees());
        }
        // With the feasibility term in the target: the same constraint.
        let feasibility = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
        let mh_f = metropolis_hastings_with(&scorer, Some(&feasibility), &grasps, Some(&cone), &cfg, seed, &Silent).unwrap();
        for r in &mh_f {
            prop_assert!(cone.contains(&r.grasp.approach()), "MH with f left the cone: {} deg > {half_angle}", cone.angle_to(&r.grasp.approach()).to_degrees());
        }
        let ga = gradient_ascent(&scorer, &grasps, Some(&cone), &cfg, &Silent).unwrap();
        for r in &ga {
            prop_assert!(cone.contains(&r.grasp.approach()));
        }
        for g in &grasps {
            prop_assert!(cone.contains(&project_into_cone(g, &cone).approach()));
        }
    }
}

#[test]
fn loaded_weights_carry_a_fingerprint_of_their_files() {
    let dir = tempfile::tempdir().unwrap();
    let in_memory = save_random_weights(dir.path());
    assert_eq!(in_memory.fingerprint, "");
    let a = Sampler::load(dir.path()).unwrap().fingerprint;
    assert_eq!(a.len(), 12);
    assert!(a.bytes().all(|b| b.is_ascii_hexdigit()));
    assert_eq!(Sampler::load(dir.path()).unwrap().fingerprint, a);
    // Other discriminator weights: another fingerprint.
    let (_, vm) = capgrasp_models::weights::build_discriminator_seeded(
        &tiny_discriminator(),
        &Device::Cpu,
        9,
    )
    .unwrap();
    weights::save_varmap(&vm, &dir.path().join(weights::DISCRIMINATOR_WEIGHTS)).unwrap();
    assert_ne!(Sampler::load(dir.path()).unwrap().fingerprint, a);
}

#[test]
fn smoothed_scores_average_the_grasp_and_its_copies() {
    let dev = Device::Cpu;
    let (disc, _vm) = build_discriminator(&tiny_discriminator(), &dev).unwrap();
    let prepared =
        PreparedCloud::new(&tiny_backbone(), &box_cloud(Vector3::zeros(), 200, 3)).unwrap();
    let scorer = GraspScorer {
        discriminator: &disc,
        cloud: &prepared.points,
        grouping: &prepared.grouping,
        device: &dev,
    };
    let grasps: Vec<_> = (0..7)
        .map(|i| {
            grasp_towards(
                Vector3::new(0.1 * i as f64, -1.0, 0.2),
                Vector3::new(0.0, 0.01 * i as f64, 0.0),
                0.3 * i as f64,
            )
        })
        .collect();
    let plain = scorer.scores(&grasps).unwrap();
    // No copies: the plain scores (batched in other chunks: equal up to rounding).
    let none = smoothed_scores(&scorer, &grasps, &ScoreSmoothing::none(), 5, 3).unwrap();
    for (a, b) in none.iter().zip(&plain) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
    // Zero-size jitter: copies equal the grasp, so the mean is its score.
    let still = ScoreSmoothing {
        copies: 4,
        translation: 0.0,
        rotation: 0.0,
    };
    let same = smoothed_scores(&scorer, &grasps, &still, 5, 4).unwrap();
    for (a, b) in same.iter().zip(&plain) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
    // Real jitter: deterministic for a seed, independent of the chunk size, and not
    // the plain score.
    let s = ScoreSmoothing::default();
    let a = smoothed_scores(&scorer, &grasps, &s, 5, 256).unwrap();
    let b = smoothed_scores(&scorer, &grasps, &s, 5, 5).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-5);
    }
    assert!(a.iter().zip(&plain).any(|(x, y)| (x - y).abs() > 1e-6));
    assert!(
        ScoreSmoothing {
            copies: 65,
            ..s.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        ScoreSmoothing {
            translation: f64::NAN,
            ..s
        }
        .validate()
        .is_err()
    );
}

#[test]
fn refinement_keeps_the_start_when_it_ranks_higher() {
    // The ranking score decides "keep the best", with the same jitter for a chain's end
    // and its (projected) start, so each refined grasp scores at least its start: with
    // zero steps nothing changes, with steps the mean score cannot drop.
    let dir = tempfile::tempdir().unwrap();
    let mut s = save_random_weights(dir.path());
    let cloud = box_cloud(Vector3::new(0.0, 0.0, 0.4), 400, 8);
    let cone = Cone::from_degrees(Vector3::new(0.0, 0.0, -1.0), 40.0).unwrap();
    let plain = s
        .sample(&cloud, &cone, 16, RefineMode::None, 3, &Silent)
        .unwrap();
    s.refine.mh_steps = 0;
    let unmoved = s
        .sample(&cloud, &cone, 16, RefineMode::Constrained, 3, &Silent)
        .unwrap();
    // Starts already in the cone and no steps: the same grasps with the same scores.
    let in_cone: Vec<_> = plain.grasps.iter().filter(|g| g.in_cone).collect();
    for g in &in_cone {
        assert!(
            unmoved
                .grasps
                .iter()
                .any(|u| u.grasp == g.grasp && u.score == g.score),
            "an in-cone start changed without refinement steps"
        );
    }
    s.refine.mh_steps = 10;
    let refined = s
        .sample(&cloud, &cone, 16, RefineMode::Constrained, 3, &Silent)
        .unwrap();
    let mean = |o: &capgrasp_models::SampleOutput| {
        o.grasps.iter().map(|g| f64::from(g.score)).sum::<f64>() / o.grasps.len() as f64
    };
    assert!(mean(&refined) >= mean(&unmoved) - 1e-6);
    assert_eq!(refined.kept_ratio, 1.0);
}
