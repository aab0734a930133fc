//! Shapes and gradient flow of every network, a loss that decreases on a tiny overfit
//! set, and the trainers' checkpoint / resume behaviour.

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::{Optimizer, VarBuilder, VarMap};
use capgrasp_models::conditioning::{
    PreparedCloud, control_point_targets, control_points_f32, grasp_features,
};
use capgrasp_models::loss::{
    bce_with_logits, control_point_l1, control_points_tensor, kl_divergence,
};
use capgrasp_models::nets::pointnet2::{farthest_point_sample, points_tensor};
use capgrasp_models::nets::{BatchGrouping, Cvae, Discriminator, GroupingSample};
use capgrasp_models::task::{Silent, Task};
use capgrasp_models::train::{
    DiscriminatorTrainConfig, GraspLabeler, ProposalConfig, SampleMix, SamplerTrainConfig,
    TrainConfig, train_discriminator, train_sampler,
};
use capgrasp_models::{ApproachSpace, Grasp, ModelError, PANDA_CONTROL_POINTS};
use common::*;
use nalgebra::{Point3, Vector3};

fn batch_inputs<'a>(cloud: &'a PreparedCloud, m: usize) -> Vec<GroupingSample<'a>> {
    (0..m)
        .map(|_| GroupingSample {
            grouping: &cloud.grouping,
            cloud: &cloud.points,
            prefix: &[],
        })
        .collect()
}

fn clouds(points: &[Point3<f32>], m: usize) -> Tensor {
    BatchGrouping::clouds_tensor(&vec![points; m], &Device::Cpu).unwrap()
}

#[test]
fn fps_spreads_points_and_repeats_when_short() {
    let pts: Vec<Point3<f32>> = (0..10).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
    let idx = farthest_point_sample(&pts, 3);
    assert_eq!(idx, vec![0, 9, 4]);
    let idx = farthest_point_sample(&pts[..2], 5);
    assert_eq!(idx, vec![0, 1, 0, 1, 0]);
}

#[test]
fn cvae_shapes_and_gradients_reach_every_weight() {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let net = Cvae::new(&tiny_cvae(), VarBuilder::from_varmap(&vm, DType::F32, &dev)).unwrap();
    let cloud = PreparedCloud::new(
        &tiny_backbone(),
        &box_cloud(Vector3::new(0.1, 0.2, 0.3), 400, 1),
    )
    .unwrap();
    // The cloud is centred.
    let c = capgrasp_models::nets::pointnet2::centroid(&cloud.points);
    assert!(c.norm() < 1e-5);
    let m = 3;
    let samples = batch_inputs(&cloud, m);
    let g = BatchGrouping::new(&tiny_backbone(), &samples, &dev).unwrap();
    let pos = g.positions(None, &clouds(&cloud.points, m)).unwrap();
    let grasp = grasp_towards(-Vector3::y(), Vector3::zeros(), 0.3);
    let gf = Tensor::from_vec([grasp_features(&grasp, 0.1); 3].concat(), (m, 7), &dev).unwrap();
    let alpha = Tensor::full(0.5f32, (m, 1), &dev).unwrap();
    let (mu, logvar) = net.encode(&g, &pos, &gf, &alpha).unwrap();
    assert_eq!(mu.dims(), &[m, 4]);
    assert_eq!(logvar.dims(), &[m, 4]);
    let d = net.decode(&g, &pos, &mu, &alpha).unwrap();
    assert_eq!(d.quaternion.dims(), &[m, 4]);
    assert_eq!(d.translation.dims(), &[m, 3]);
    let norms: Vec<f32> = d
        .quaternion
        .sqr()
        .unwrap()
        .sum(1)
        .unwrap()
        .to_vec1()
        .unwrap();
    assert!(norms.iter().all(|n| (n - 1.0).abs() < 1e-4), "{norms:?}");
    let pred = control_points_tensor(&d.quaternion, &d.translation, &PANDA_CONTROL_POINTS).unwrap();
    let (a, b) = control_point_targets(&[grasp; 3]);
    let ta = Tensor::from_vec(a, (m, 6, 3), &dev).unwrap();
    let tb = Tensor::from_vec(b, (m, 6, 3), &dev).unwrap();
    let loss = (control_point_l1(&pred, &ta, &tb)
        .unwrap()
        .mean_all()
        .unwrap()
        + kl_divergence(&mu, &logvar).unwrap().mean_all().unwrap())
    .unwrap();
    let grads = loss.backward().unwrap();
    let vars = vm.data().lock().unwrap();
    assert!(!vars.is_empty());
    for (name, v) in vars.iter() {
        let gr = grads
            .get(v.as_tensor())
            .unwrap_or_else(|| panic!("no gradient for {name}"));
        let s: f32 = gr.abs().unwrap().sum_all().unwrap().to_scalar().unwrap();
        assert!(s.is_finite() && s > 0.0, "zero gradient for {name}");
    }
}

#[test]
fn control_points_tensor_matches_geometry() {
    let g = grasp_towards(
        Vector3::new(0.3, -1.0, 0.2),
        Vector3::new(0.01, 0.02, -0.03),
        1.1,
    );
    let q = g.wxyz();
    let qt = Tensor::from_vec(q.map(|v| v as f32).to_vec(), (1, 4), &Device::Cpu).unwrap();
    let p = g.position.cast::<f32>();
    let tt = Tensor::from_vec(vec![p.x, p.y, p.z], (1, 3), &Device::Cpu).unwrap();
    let h: Vec<Vec<Vec<f32>>> = control_points_tensor(&qt, &tt, &PANDA_CONTROL_POINTS)
        .unwrap()
        .to_vec3()
        .unwrap();
    for (a, b) in h[0].iter().zip(control_points_f32(&g)) {
        assert!((Vector3::new(a[0], a[1], a[2]) - b.coords).norm() < 1e-5);
    }
}

#[test]
fn discriminator_shapes_and_gradients_reach_weights_and_grasp() {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let net = Discriminator::new(
        &tiny_discriminator(),
        VarBuilder::from_varmap(&vm, DType::F32, &dev),
    )
    .unwrap();
    let cloud = PreparedCloud::new(&tiny_backbone(), &box_cloud(Vector3::zeros(), 400, 2)).unwrap();
    let grasps = [
        grasp_towards(-Vector3::z(), Vector3::new(0.0, 0.0, 0.03), 0.0),
        grasp_towards(Vector3::x(), Vector3::new(-0.05, 0.0, 0.0), 0.5),
    ];
    let prefix: Vec<Vec<Point3<f32>>> = grasps.iter().map(control_points_f32).collect();
    let samples: Vec<GroupingSample<'_>> = prefix
        .iter()
        .map(|p| GroupingSample {
            grouping: &cloud.grouping,
            cloud: &cloud.points,
            prefix: p,
        })
        .collect();
    let g = BatchGrouping::new(&tiny_backbone(), &samples, &dev).unwrap();
    let pre = candle_core::Var::from_tensor(&points_tensor(&prefix, &dev).unwrap()).unwrap();
    let pos = g
        .positions(Some(pre.as_tensor()), &clouds(&cloud.points, 2))
        .unwrap();
    let logits = net.forward(&g, &pos).unwrap();
    assert_eq!(logits.dims(), &[2]);
    let labels = Tensor::new(&[1f32, 0.0], &dev).unwrap();
    let loss = bce_with_logits(&logits, &labels).unwrap();
    let grads = loss.backward().unwrap();
    for (name, v) in vm.data().lock().unwrap().iter() {
        let gr = grads
            .get(v.as_tensor())
            .unwrap_or_else(|| panic!("no gradient for {name}"));
        assert!(
            gr.abs()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
                > 0.0,
            "zero gradient for {name}"
        );
    }
    let gp = grads
        .get(pre.as_tensor())
        .expect("gradient reaches the control points");
    assert!(
        gp.abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
            > 0.0
    );
}

#[test]
fn bce_matches_closed_form() {
    let dev = Device::Cpu;
    let x = Tensor::new(&[2.0f32, -1.0], &dev).unwrap();
    let y = Tensor::new(&[1.0f32, 1.0], &dev).unwrap();
    let l: f32 = bce_with_logits(&x, &y).unwrap().to_scalar().unwrap();
    let expect = (-(1.0 / (1.0 + (-2.0f32).exp())).ln() - (1.0 / (1.0 + 1.0f32.exp())).ln()) / 2.0;
    assert!((l - expect).abs() < 1e-5);
}

#[test]
fn cvae_loss_decreases_on_a_tiny_overfit_set() {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let net = Cvae::new(&tiny_cvae(), VarBuilder::from_varmap(&vm, DType::F32, &dev)).unwrap();
    let cloud = PreparedCloud::new(&tiny_backbone(), &box_cloud(Vector3::zeros(), 400, 3)).unwrap();
    let space = ApproachSpace::new(&nalgebra::Unit::new_normalize(Vector3::new(0.2, 0.1, -1.0)));
    let pts = cloud.in_approach_space(&space);
    let grasps: Vec<Grasp> = (0..4)
        .map(|i| {
            let g = grasp_towards(-Vector3::z(), Vector3::new(0.0, 0.0, 0.03), i as f64 * 0.7);
            cloud.grasp_to_approach(&space, &g)
        })
        .collect();
    let m = grasps.len();
    let samples: Vec<GroupingSample<'_>> = (0..m)
        .map(|_| GroupingSample {
            grouping: &cloud.grouping,
            cloud: &pts,
            prefix: &[],
        })
        .collect();
    let g = BatchGrouping::new(&tiny_backbone(), &samples, &dev).unwrap();
    let pos = g.positions(None, &clouds(&pts, m)).unwrap();
    let gf: Vec<f32> = grasps.iter().flat_map(|g| grasp_features(g, 0.1)).collect();
    let gf = Tensor::from_vec(gf, (m, 7), &dev).unwrap();
    let alpha = Tensor::full(0.6f32, (m, 1), &dev).unwrap();
    let (a, b) = control_point_targets(&grasps);
    let ta = Tensor::from_vec(a, (m, 6, 3), &dev).unwrap();
    let tb = Tensor::from_vec(b, (m, 6, 3), &dev).unwrap();
    let mut opt = candle_nn::AdamW::new_lr(vm.all_vars(), 3e-3).unwrap();
    let mut losses = Vec::new();
    for _ in 0..80 {
        let (mu, logvar) = net.encode(&g, &pos, &gf, &alpha).unwrap();
        let d = net.decode(&g, &pos, &mu, &alpha).unwrap();
        let pred =
            control_points_tensor(&d.quaternion, &d.translation, &PANDA_CONTROL_POINTS).unwrap();
        let rec = control_point_l1(&pred, &ta, &tb)
            .unwrap()
            .mean_all()
            .unwrap();
        let loss = (&rec
            + (kl_divergence(&mu, &logvar).unwrap().mean_all().unwrap() * 1e-2).unwrap())
        .unwrap();
        losses.push(rec.to_scalar::<f32>().unwrap());
        opt.backward_step(&loss).unwrap();
    }
    let first = losses[0];
    let last = *losses.last().unwrap();
    assert!(last < 0.5 * first, "reconstruction loss {first} -> {last}");
}

fn tiny_train_config(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        batch_size: 4,
        learning_rate: 3e-3,
        samples_per_epoch: 8,
        validation_samples: 8,
        validation_fraction: 0.34,
        seed: 7,
        ..Default::default()
    }
}

/// Cancels at the n-th checkpoint.
struct CancelAfter(std::sync::atomic::AtomicUsize);

impl Task for CancelAfter {
    fn progress(&self, _: f64, _: &str) {}
    fn is_cancelled(&self) -> bool {
        self.0.fetch_sub(1, std::sync::atomic::Ordering::Relaxed) <= 1
    }
}

#[test]
fn sampler_training_checkpoints_and_resumes() {
    let set = box_set(3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = SamplerTrainConfig {
        model: tiny_cvae(),
        training: tiny_train_config(3),
        beta: 1e-2,
        beta_warmup_epochs: 0.0,
    };
    // Preparing clouds checkpoints once per side; each epoch has 2 steps: the 5th checkpoint is in epoch 2.
    let cancel = CancelAfter(std::sync::atomic::AtomicUsize::new(5));
    match train_sampler(&set, &cfg, dir.path(), true, &cancel) {
        Err(ModelError::Cancelled(_)) => {}
        other => panic!(
            "expected cancellation, got {:?}",
            other.map(|r| r.epochs.len())
        ),
    }
    let state: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("sampler_state.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(state["epochs_done"], 1);
    let report = train_sampler(&set, &cfg, dir.path(), true, &Silent).unwrap();
    assert_eq!(report.epochs.len(), 3);
    assert!(
        report
            .epochs
            .iter()
            .all(|e| e.train_loss.is_finite() && e.validation_loss.is_finite())
    );
    assert!(report.epochs[2].learning_rate < report.epochs[0].learning_rate);
    for f in ["sampler.safetensors", "sampler.json", "sampler_recipe.json"] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    // A different configuration cannot resume this checkpoint.
    let mut other = cfg.clone();
    other.training.learning_rate = 1e-3;
    assert!(matches!(
        train_sampler(&set, &other, dir.path(), true, &Silent),
        Err(ModelError::BadConfig(_))
    ));
}

#[test]
fn discriminator_training_reports_auc() {
    let set = box_set(3);
    let dir = tempfile::tempdir().unwrap();
    let cfg = DiscriminatorTrainConfig {
        model: tiny_discriminator(),
        training: tiny_train_config(2),
        ..Default::default()
    };
    let report = train_discriminator(&set, &cfg, None, dir.path(), false, &Silent).unwrap();
    assert_eq!(report.epochs.len(), 2);
    let auc = report.epochs[1]
        .validation_auc
        .expect("both classes in validation");
    assert!((0.0..=1.0).contains(&auc));
    assert!(dir.path().join("discriminator.safetensors").is_file());
}

/// Labels a grasp a success when its position lies above the object's centre (any
/// fixed rule will do: the test is about which grasps reach the labeller).
struct CountingLabeler(std::sync::atomic::AtomicUsize);

impl GraspLabeler for CountingLabeler {
    fn label(&self, _object: usize, grasps: &[Grasp]) -> Vec<bool> {
        self.0
            .fetch_add(grasps.len(), std::sync::atomic::Ordering::Relaxed);
        grasps.iter().map(|g| g.position.y > 0.0).collect()
    }
}

fn read_recipe(dir: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("discriminator_recipe.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn discriminator_trains_on_labelled_sampler_proposals() {
    let set = box_set(3);
    let sampler_dir = tempfile::tempdir().unwrap();
    let scfg = SamplerTrainConfig {
        model: tiny_cvae(),
        training: tiny_train_config(1),
        ..Default::default()
    };
    train_sampler(&set, &scfg, sampler_dir.path(), false, &Silent).unwrap();

    let proposals = ProposalConfig {
        sampler: sampler_dir.path().to_path_buf(),
        cones_per_object: 2,
        grasps_per_cone: 3,
        ..Default::default()
    };
    let cfg = DiscriminatorTrainConfig {
        model: tiny_discriminator(),
        training: tiny_train_config(1),
        // Only the proposals: training fails if none were made or labelled.
        mix: SampleMix {
            positives: 0.0,
            hard_negatives: 0.0,
            failures: 0.0,
            proposals: 1.0,
        },
        perturbed_per_object: 4,
        proposals: Some(proposals),
        ..Default::default()
    };
    let out = tempfile::tempdir().unwrap();
    // Without a simulator to label them, proposals are refused.
    assert!(matches!(
        train_discriminator(&set, &cfg, None, out.path(), false, &Silent),
        Err(ModelError::BadConfig(_))
    ));
    let labeler = CountingLabeler(Default::default());
    let report =
        train_discriminator(&set, &cfg, Some(&labeler), out.path(), false, &Silent).unwrap();
    assert_eq!(report.epochs.len(), 1);
    // Per object: 4 perturbed positives, then 2 cones x 3 proposals, each with one
    // perturbed copy.
    assert_eq!(
        labeler.0.load(std::sync::atomic::Ordering::Relaxed),
        3 * (4 + 2 * 3 * 2)
    );
    let recipe = read_recipe(out.path());
    let fingerprint = recipe["proposal_sampler"]["sha256_12"].as_str().unwrap();
    assert_eq!(fingerprint.len(), 12);
    assert!(recipe.get("proposal_refiner").is_none());

    // Refined by the discriminator just trained: each cone adds its 3 constrained-
    // refinement results, and the recipe names that critic.
    let mut refined = cfg.clone();
    refined.proposals.as_mut().unwrap().refined_by = Some(out.path().to_path_buf());
    let out2 = tempfile::tempdir().unwrap();
    let labeler = CountingLabeler(Default::default());
    train_discriminator(&set, &refined, Some(&labeler), out2.path(), false, &Silent).unwrap();
    assert_eq!(
        labeler.0.load(std::sync::atomic::Ordering::Relaxed),
        3 * (4 + 2 * 3 * 3)
    );
    let recipe = read_recipe(out2.path());
    assert_eq!(
        recipe["proposal_refiner"]["sha256_12"]
            .as_str()
            .unwrap()
            .len(),
        12
    );
    // A folder without a discriminator is a clear error, not a silent skip.
    let mut missing = refined.clone();
    missing.proposals.as_mut().unwrap().refined_by = Some(sampler_dir.path().join("none"));
    let out3 = tempfile::tempdir().unwrap();
    assert!(
        train_discriminator(&set, &missing, Some(&labeler), out3.path(), false, &Silent).is_err()
    );
}

#[test]
fn bad_training_sets_are_rejected() {
    let mut set = box_set(1);
    set.objects[0].success.pop();
    assert!(matches!(set.validate(), Err(ModelError::BadTrainingSet(_))));
    let empty = capgrasp_models::TrainingSet::default();
    let cfg = SamplerTrainConfig::default();
    let dir = tempfile::tempdir().unwrap();
    assert!(train_sampler(&empty, &cfg, dir.path(), false, &Silent).is_err());
}
