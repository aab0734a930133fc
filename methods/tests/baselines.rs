//! The learned baselines end to end on tiny weights that the project's own trainers
//! make in a temporary folder: registration (and unavailability with a reason), and
//! the kept ratio each method reports.

use std::path::Path;
use std::sync::Arc;

use capgrasp_methods::{ObjectInput, Registry, SampleRequest, gonet, graspnet};
use capgrasp_models::conditioning::ApproachBins;
use capgrasp_models::nets::cvae::Conditioning;
use capgrasp_models::nets::{
    CvaeConfig, DiscriminatorConfig, PointNet2Config, SetAbstractionConfig,
};
use capgrasp_models::sampler::Sampler;
use capgrasp_models::task::Silent;
use capgrasp_models::train::{
    DiscriminatorTrainConfig, SamplerTrainConfig, TrainConfig, train_discriminator, train_sampler,
};
use capgrasp_models::{Cone, Grasp, TrainingObject, TrainingSet, View};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

const BINS: ApproachBins = ApproachBins { yaw: 4, pitch: 2 };

fn tiny_backbone() -> PointNet2Config {
    PointNet2Config {
        num_points: 128,
        levels: vec![SetAbstractionConfig {
            npoint: 16,
            radius: 0.05,
            nsample: 8,
            mlp: vec![16, 16],
        }],
        global_mlp: vec![16, 32],
        fc: vec![32],
        global_scale: 0.1,
    }
}

fn box_cloud(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let h = [0.03f32, 0.02, 0.04];
    (0..n)
        .map(|_| {
            let mut p = [0.0f32; 3];
            for (k, v) in p.iter_mut().enumerate() {
                *v = rng.random_range(-h[k]..h[k]);
            }
            let axis = rng.random_range(0..3);
            p[axis] = if rng.random::<bool>() {
                h[axis]
            } else {
                -h[axis]
            };
            Point3::new(p[0], p[1], p[2])
        })
        .collect()
}

/// Grasps from every side of a box: successes approach along +-x, +-y, +-z.
fn training_set() -> TrainingSet {
    let mut grasps = Vec::new();
    let mut success = Vec::new();
    for (i, a) in [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ]
    .into_iter()
    .enumerate()
    {
        let r = UnitQuaternion::rotation_between(&Vector3::z(), &-a).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let g = Grasp::new(r, a * 0.12);
        grasps.push(g);
        success.push(true);
        grasps.push(Grasp::new(
            r,
            a * 0.3 + Vector3::new(0.0, 0.01 * i as f64, 0.0),
        ));
        success.push(false);
    }
    TrainingSet {
        objects: (0..2)
            .map(|i| TrainingObject {
                name: format!("box{i}"),
                views: vec![View {
                    cloud: box_cloud(200, i),
                    camera_from_object: Isometry3::identity(),
                }],
                grasps: grasps.clone(),
                success: success.clone(),
                hard_negatives: Vec::new(),
            })
            .collect(),
        recipe: serde_json::json!({"generator": "methods/tests/baselines"}),
    }
}

fn train_config() -> TrainConfig {
    TrainConfig {
        epochs: 1,
        batch_size: 8,
        samples_per_epoch: 8,
        validation_samples: 4,
        validation_fraction: 0.0,
        ..Default::default()
    }
}

/// A weights folder as the project lays it out: the CAPGrasp discriminator at the top,
/// the baselines' samplers in `graspnet/` and `gonet/`, all made by the trainers.
fn trained_weights(dir: &Path) {
    let set = training_set();
    let d = DiscriminatorTrainConfig {
        model: DiscriminatorConfig {
            backbone: tiny_backbone(),
        },
        training: train_config(),
        ..Default::default()
    };
    train_discriminator(&set, &d, None, dir, false, &Silent).unwrap();
    for (sub, condition) in [
        (graspnet::WEIGHTS_SUBDIR, Conditioning::Unconditioned),
        (gonet::WEIGHTS_SUBDIR, Conditioning::Bins(BINS)),
    ] {
        let s = SamplerTrainConfig {
            model: CvaeConfig {
                backbone: tiny_backbone(),
                latent: 4,
                condition,
            },
            training: train_config(),
            beta: 1e-2,
            beta_warmup_epochs: 0.0,
        };
        train_sampler(&set, &s, &dir.join(sub), false, &Silent).unwrap();
    }
}

fn object() -> ObjectInput {
    ObjectInput {
        cloud: box_cloud(300, 11)
            .into_iter()
            .map(|p| p + Vector3::new(0.2, -0.1, 0.5))
            .collect(),
        ..Default::default()
    }
}

#[test]
fn baselines_register_sample_and_report_their_kept_ratio() {
    let dir = tempfile::tempdir().unwrap();
    trained_weights(dir.path());
    let registry = Registry::standard(Some(dir.path()));
    // No CAPGrasp sampler in the folder: those stay unavailable, the baselines load.
    assert!(registry.get("capgrasp-nr").is_err());
    let object = object();
    let cone = Cone::from_degrees(Vector3::new(0.2, -1.0, 0.1), 60.0).unwrap();
    let request = SampleRequest {
        cone,
        n: 60,
        seed: 4,
    };

    // graspnet-filter: the kept ratio is the in-cone fraction of the raw samples, and
    // exactly those are returned.
    let sampler =
        Sampler::load_split(&dir.path().join(graspnet::WEIGHTS_SUBDIR), dir.path()).unwrap();
    let raw = sampler
        .sample_unconditioned(&object.cloud, request.n, request.seed, &Silent)
        .unwrap();
    let inside = raw.iter().filter(|g| cone.contains(&g.approach())).count();
    let out = registry
        .get("graspnet-filter")
        .unwrap()
        .sample(&object, &request, &Silent)
        .unwrap();
    assert!((out.kept_ratio - inside as f64 / 60.0).abs() < 1e-12);
    assert_eq!(out.grasps.len(), inside);
    assert!(
        out.grasps
            .iter()
            .all(|g| g.in_cone && cone.contains(&g.grasp.approach()))
    );
    assert!(out.grasps.windows(2).all(|w| w[0].score >= w[1].score));

    // -ur: refined first (grasps move), then filtered; the ratio is measured after refinement.
    let ur = registry
        .get("graspnet-filter-ur")
        .unwrap()
        .sample(&object, &request, &Silent)
        .unwrap();
    assert!((0.0..=1.0).contains(&ur.kept_ratio));
    assert_eq!(ur.grasps.len(), (ur.kept_ratio * 60.0).round() as usize);
    assert!(ur.grasps.iter().all(|g| g.in_cone));

    // gonet-discrete: every requested grasp comes back, unfiltered, with the in-cone fraction.
    let go = registry
        .get("gonet-discrete")
        .unwrap()
        .sample(&object, &request, &Silent)
        .unwrap();
    assert_eq!(go.grasps.len(), 60);
    let kept = go.grasps.iter().filter(|g| g.in_cone).count();
    assert!((go.kept_ratio - kept as f64 / 60.0).abs() < 1e-12);
    assert!(
        go.grasps
            .iter()
            .all(|g| g.in_cone == cone.contains(&g.grasp.approach()))
    );
    // Deterministic for a seed.
    let again = registry
        .get("gonet-discrete")
        .unwrap()
        .sample(&object, &request, &Silent)
        .unwrap();
    assert_eq!(
        go.grasps.iter().map(|g| g.grasp).collect::<Vec<_>>(),
        again.grasps.iter().map(|g| g.grasp).collect::<Vec<_>>()
    );
}

#[test]
fn missing_or_mismatched_baseline_weights_are_unavailable_with_a_reason() {
    let empty = tempfile::tempdir().unwrap();
    let r = Registry::standard(Some(empty.path()));
    for name in ["graspnet-filter", "graspnet-filter-ur", "gonet-discrete"] {
        let e = r.get(name).err().unwrap().to_string();
        assert!(
            e.contains("not available") && e.contains("capgrasp train sampler"),
            "{e}"
        );
    }
    // The GoNet sampler where the GraspNet one should be: refused, not misused.
    let dir = tempfile::tempdir().unwrap();
    trained_weights(dir.path());
    let gonet_dir = dir.path().join(gonet::WEIGHTS_SUBDIR);
    let sampler = Arc::new(Sampler::load_split(&gonet_dir, dir.path()).unwrap());
    let e = graspnet::GraspNetFilter::new(sampler.clone(), capgrasp_models::RefineMode::None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("bins"), "{e}");
    std::fs::remove_dir_all(dir.path().join(graspnet::WEIGHTS_SUBDIR)).unwrap();
    std::fs::rename(&gonet_dir, dir.path().join(graspnet::WEIGHTS_SUBDIR)).unwrap();
    let r = Registry::standard(Some(dir.path()));
    let e = r.get("graspnet-filter").err().unwrap().to_string();
    assert!(e.contains("unconditioned"), "{e}");
    assert!(r.get("gonet-discrete").is_err());
    assert_eq!(gonet::GoNetDiscrete::new(sampler).unwrap().bins(), BINS);
}
