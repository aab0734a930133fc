//! The baselines' conditionings: config compatibility (a config without `condition` is
//! CAPGrasp's alpha), network shapes and gradients per mode, a loss that decreases per
//! mode through the real trainer, and the sampler's baseline entry points.

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use capgrasp_models::conditioning::{ApproachBins, PreparedCloud, grasp_features};
use capgrasp_models::nets::cvae::Conditioning;
use capgrasp_models::nets::{BatchGrouping, Cvae, CvaeConfig, GroupingSample};
use capgrasp_models::task::Silent;
use capgrasp_models::train::{SamplerTrainConfig, TrainConfig, train_sampler};
use capgrasp_models::weights::{self, build_cvae, build_discriminator};
use capgrasp_models::{Cone, ModelError, RefineMode, Sampler};
use common::*;
use nalgebra::Vector3;

const BINS: ApproachBins = ApproachBins { yaw: 8, pitch: 4 };

fn cvae_with(condition: Conditioning) -> CvaeConfig {
    CvaeConfig {
        condition,
        ..tiny_cvae()
    }
}

#[test]
fn a_config_without_condition_is_alpha_and_alpha_is_not_written() {
    let json = serde_json::json!({
        "backbone": tiny_backbone(),
        "latent": 4,
    });
    let cfg: CvaeConfig = serde_json::from_value(json.clone()).unwrap();
    assert_eq!(cfg.condition, Conditioning::Alpha);
    assert_eq!(cfg.condition_dim(), 1);
    // Written back byte-for-byte as before (checkpoint resume compares configs).
    assert_eq!(serde_json::to_value(&cfg).unwrap(), json);
    // The baselines' forms.
    let none: CvaeConfig = serde_json::from_str(r#"{"condition": "none"}"#).unwrap();
    assert_eq!(none.condition, Conditioning::Unconditioned);
    assert_eq!(
        none.backbone,
        CvaeConfig::small().backbone,
        "missing fields are small()"
    );
    let bins: CvaeConfig =
        serde_json::from_str(r#"{"condition": {"bins": {"yaw": 8, "pitch": 4}}}"#).unwrap();
    assert_eq!(bins.condition, Conditioning::Bins(BINS));
    assert_eq!(bins.condition_dim(), 32);
    let again: CvaeConfig = serde_json::from_value(serde_json::to_value(&bins).unwrap()).unwrap();
    assert_eq!(again, bins);
    assert!(serde_json::from_str::<CvaeConfig>(r#"{"condition": "cone"}"#).is_err());
    // A whole training config with only the condition given.
    let t: SamplerTrainConfig =
        serde_json::from_str(r#"{"model": {"condition": "none"}}"#).unwrap();
    assert_eq!(t.model.condition, Conditioning::Unconditioned);
}

#[test]
fn alpha_weights_saved_before_the_field_existed_still_load_and_agree() {
    let dir = tempfile::tempdir().unwrap();
    let dev = Device::Cpu;
    let (net, vm) = build_cvae(&tiny_cvae(), &dev).unwrap();
    weights::save_varmap(&vm, &dir.path().join(weights::SAMPLER_WEIGHTS)).unwrap();
    // The config JSON exactly as the code before the field wrote it.
    weights::write_json(
        &dir.path().join(weights::SAMPLER_CONFIG),
        &serde_json::json!({"model": {"backbone": tiny_backbone(), "latent": 4}}),
    )
    .unwrap();
    let loaded = weights::load_cvae(dir.path(), &dev).unwrap();
    assert_eq!(loaded.config().condition, Conditioning::Alpha);
    let cloud = PreparedCloud::new(&tiny_backbone(), &box_cloud(Vector3::zeros(), 300, 2)).unwrap();
    let z = Tensor::new(&[[0.1f32, -0.2, 0.3, 0.0], [1.0, 0.5, -1.0, 0.2]], &dev).unwrap();
    let a = Tensor::full(0.7f32, (2, 1), &dev).unwrap();
    let decode = |n: &Cvae| {
        let (g, pos) = grouped(&cloud, 2);
        let d = n.decode(&g, &pos, &z, &a).unwrap();
        (
            d.quaternion.to_vec2::<f32>().unwrap(),
            d.translation.to_vec2::<f32>().unwrap(),
        )
    };
    assert_eq!(decode(&net), decode(&loaded));
}

fn grouped(cloud: &PreparedCloud, m: usize) -> (BatchGrouping, Tensor) {
    let dev = Device::Cpu;
    let samples: Vec<GroupingSample<'_>> = (0..m)
        .map(|_| GroupingSample {
            grouping: &cloud.grouping,
            cloud: &cloud.points,
            prefix: &[],
        })
        .collect();
    let g = BatchGrouping::new(&cloud_backbone(), &samples, &dev).unwrap();
    let clouds = BatchGrouping::clouds_tensor(&vec![cloud.points.as_slice(); m], &dev).unwrap();
    let pos = g.positions(None, &clouds).unwrap();
    (g, pos)
}

fn cloud_backbone() -> capgrasp_models::nets::PointNet2Config {
    tiny_backbone()
}

#[test]
fn every_conditioning_has_the_right_shapes_and_gradients() {
    let dev = Device::Cpu;
    let cloud = PreparedCloud::new(&tiny_backbone(), &box_cloud(Vector3::zeros(), 300, 4)).unwrap();
    let m = 3;
    for (condition, rows) in [
        (Conditioning::Alpha, vec![vec![0.4f32]; m]),
        (Conditioning::Unconditioned, vec![Vec::new(); m]),
        (
            Conditioning::Bins(BINS),
            (0..m).map(|i| BINS.one_hot(i * 7)).collect(),
        ),
    ] {
        let vm = VarMap::new();
        let net = Cvae::new(
            &cvae_with(condition),
            VarBuilder::from_varmap(&vm, DType::F32, &dev),
        )
        .unwrap();
        let c = net.condition_tensor(&rows, &dev).unwrap();
        assert_eq!(c.dims(), &[m, condition.dim()]);
        let (g, pos) = grouped(&cloud, m);
        let grasp = grasp_towards(-Vector3::y(), Vector3::zeros(), 0.3);
        let gf = Tensor::from_vec([grasp_features(&grasp, 0.1); 3].concat(), (m, 7), &dev).unwrap();
        let (mu, logvar) = net.encode(&g, &pos, &gf, &c).unwrap();
        assert_eq!(mu.dims(), &[m, 4]);
        assert_eq!(logvar.dims(), &[m, 4]);
        let d = net.decode(&g, &pos, &mu, &c).unwrap();
        assert_eq!(d.quaternion.dims(), &[m, 4]);
        assert_eq!(d.translation.dims(), &[m, 3]);
        let loss = (d.translation.sqr().unwrap().sum_all().unwrap()
            + d.quaternion.sum_all().unwrap())
        .unwrap();
        let grads = loss.backward().unwrap();
        for (name, v) in vm.data().lock().unwrap().iter() {
            // mu's gradient reaches the encoder; logvar only feeds the KL term.
            if name.starts_with("logvar") {
                continue;
            }
            let s: f32 = grads
                .get(v.as_tensor())
                .unwrap_or_else(|| panic!("{condition:?}: no gradient for {name}"))
                .abs()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar()
                .unwrap();
            assert!(
                s.is_finite() && s > 0.0,
                "{condition:?}: zero gradient for {name}"
            );
        }
        // A condition of the wrong width is an error, not a silently wrong input.
        let wrong = Tensor::zeros((m, condition.dim() + 1), DType::F32, &dev).unwrap();
        assert!(net.decode(&g, &pos, &mu, &wrong).is_err());
        assert!(
            net.condition_tensor(&[vec![0.0; condition.dim() + 1]], &dev)
                .is_err()
        );
    }
    let bad = cvae_with(Conditioning::Bins(ApproachBins { yaw: 0, pitch: 4 }));
    assert!(matches!(
        build_cvae(&bad, &dev),
        Err(ModelError::BadConfig(_))
    ));
}

fn overfit_config(condition: Conditioning) -> SamplerTrainConfig {
    SamplerTrainConfig {
        model: cvae_with(condition),
        training: TrainConfig {
            epochs: 10,
            batch_size: 8,
            learning_rate: 3e-3,
            samples_per_epoch: 16,
            validation_samples: 8,
            validation_fraction: 0.0,
            seed: 3,
            ..Default::default()
        },
        beta: 1e-2,
        beta_warmup_epochs: 0.0,
    }
}

#[test]
fn the_trainer_overfits_a_tiny_set_in_every_mode() {
    let set = box_set(1);
    for condition in [
        Conditioning::Alpha,
        Conditioning::Unconditioned,
        Conditioning::Bins(BINS),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let cfg = overfit_config(condition);
        let report = train_sampler(&set, &cfg, dir.path(), false, &Silent).unwrap();
        let first = report.epochs[0].train_loss;
        let last = report.epochs.last().unwrap().train_loss;
        assert!(
            last < 0.7 * first,
            "{condition:?}: train loss {first} -> {last}"
        );
        // The mode is saved with the weights and comes back on load.
        let net = weights::load_cvae(dir.path(), &Device::Cpu).unwrap();
        assert_eq!(net.config().condition, condition);
    }
}

/// A sampler with random weights for `condition` (shapes and frames only).
fn random_sampler(condition: Conditioning) -> Sampler {
    let dev = Device::Cpu;
    let (cvae, _) = build_cvae(&cvae_with(condition), &dev).unwrap();
    let (disc, _) = build_discriminator(&tiny_discriminator(), &dev).unwrap();
    Sampler::new(cvae, disc, dev)
}

#[test]
fn unconditioned_sampling_is_in_the_input_frame_and_deterministic() {
    let s = random_sampler(Conditioning::Unconditioned);
    let cloud = box_cloud(Vector3::zeros(), 300, 6);
    let offset = Vector3::new(0.5f32, -0.3, 1.2);
    let moved: Vec<_> = cloud.iter().map(|p| p + offset).collect();
    let a = s.sample_unconditioned(&cloud, 20, 9, &Silent).unwrap();
    let b = s.sample_unconditioned(&moved, 20, 9, &Silent).unwrap();
    assert_eq!(a.len(), 20);
    assert_eq!(a, s.sample_unconditioned(&cloud, 20, 9, &Silent).unwrap());
    // Centring: moving the cloud moves the grasps by the same offset, nothing else.
    for (ga, gb) in a.iter().zip(&b) {
        assert!((gb.position - ga.position - offset.cast::<f64>()).norm() < 1e-5);
        assert!(ga.rotation.angle_to(&gb.rotation) < 1e-4);
    }
    // The other entry points refuse these weights with a clear message.
    let cone = Cone::from_degrees(-Vector3::y(), 30.0).unwrap();
    let e = s
        .sample(&cloud, &cone, 5, RefineMode::None, 0, &Silent)
        .err()
        .unwrap();
    assert!(e.to_string().contains("conditioned on none"), "{e}");
    assert!(s.sample_in_bins(&cloud, &[(0, 3)], 0, &Silent).is_err());
    assert!(s.sample_unconditioned(&cloud, 0, 0, &Silent).is_err());
}

#[test]
fn binned_sampling_honours_the_counts_and_scoring_sorts_and_counts_the_cone() {
    let s = random_sampler(Conditioning::Bins(BINS));
    let cloud = box_cloud(Vector3::new(0.1, 0.0, 0.4), 300, 7);
    let grasps = s
        .sample_in_bins(&cloud, &[(3, 5), (17, 2)], 1, &Silent)
        .unwrap();
    assert_eq!(grasps.len(), 7);
    let e = s
        .sample_in_bins(&cloud, &[(32, 1)], 1, &Silent)
        .err()
        .unwrap();
    assert!(e.to_string().contains("bin 32"), "{e}");
    assert!(s.sample_unconditioned(&cloud, 3, 0, &Silent).is_err());
    assert!(s.sample_in_bins(&cloud, &[(3, 0)], 1, &Silent).is_err());

    let cone = Cone::from_degrees(Vector3::new(0.0, -1.0, 0.2), 60.0).unwrap();
    let out = s
        .score_in_cone(&cloud, &cone, &grasps, RefineMode::None, 0, &Silent)
        .unwrap();
    assert_eq!(out.grasps.len(), 7);
    assert!(out.grasps.windows(2).all(|w| w[0].score >= w[1].score));
    let inside = grasps
        .iter()
        .filter(|g| cone.contains(&g.approach()))
        .count();
    assert!((out.kept_ratio - inside as f64 / 7.0).abs() < 1e-12);
    // Scoring does not move unrefined grasps.
    for sg in &out.grasps {
        let best = grasps
            .iter()
            .map(|g| (g.position - sg.grasp.position).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-6);
    }
    assert!(
        s.score_in_cone(&cloud, &cone, &[], RefineMode::None, 0, &Silent)
            .is_err()
    );
}

#[test]
fn a_binned_sampler_learns_to_follow_its_bin() {
    // Four approach directions, each at the centre of its own 8 x 4 bin (pitch -22.5,
    // yaw 22.5 + k 90 degrees: bins 12, 14, 8, 10).
    use capgrasp_models::conditioning::direction_at;
    let dirs: Vec<Vector3<f64>> = [22.5f64, 112.5, -157.5, -67.5]
        .iter()
        .map(|y| direction_at(y.to_radians(), (-22.5f64).to_radians()))
        .collect();
    let expected: Vec<usize> = dirs.iter().map(|d| BINS.bin_of(d)).collect();
    assert_eq!(expected, vec![12, 14, 8, 10]);
    let mut set = box_set(1);
    let object = &mut set.objects[0];
    object.grasps.clear();
    object.success.clear();
    for d in &dirs {
        for k in 0..4 {
            object
                .grasps
                .push(grasp_towards(*d, Vector3::zeros(), k as f64 * 0.8));
            object.success.push(true);
        }
    }
    let mut cfg = overfit_config(Conditioning::Bins(BINS));
    cfg.training.epochs = 250;
    cfg.training.samples_per_epoch = 16;
    let dir = tempfile::tempdir().unwrap();
    train_sampler(&set, &cfg, dir.path(), false, &Silent).unwrap();
    let dev = Device::Cpu;
    let cvae = weights::load_cvae(dir.path(), &dev).unwrap();
    let (disc, _) = build_discriminator(&tiny_discriminator(), &dev).unwrap();
    let s = Sampler::new(cvae, disc, dev);
    let cloud = &set.objects[0].views[0].cloud;
    let mut near = 0;
    for (d, &bin) in dirs.iter().zip(&expected) {
        let grasps = s.sample_in_bins(cloud, &[(bin, 10)], 5, &Silent).unwrap();
        near += grasps
            .iter()
            .filter(|g| g.approach().angle(d).to_degrees() < 30.0)
            .count();
    }
    // The same seed for every bin: a sampler that ignores its bin returns the same 10
    // grasps four times, at most 10 of the 40 near the asked directions (which are 90
    // degrees apart). 500 steps learn most of the bins (20 to 40 of 40 in 13 runs).
    assert!(near >= 16, "{near} of 40 grasps near their bin's direction");
}
