//! Training the CVAE with labels made on the fly for its conditioning: CAPGrasp's cone
//! labels (Algorithm 1, `Alpha`), or, for the baselines, the raw grasp in the centred
//! camera frame (`none`, 6-DoF GraspNet) and the one-hot bin of its approach there
//! (`bins`, GoNet). One loop for all three; only the labelling differs.

use std::path::Path;

use candle_core::Tensor;
use candle_nn::Optimizer;
use rand::Rng;
use rand::seq::SliceRandom;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::common::{
    Checkpoint, Clock, Conditioned, EpochRecord, TrainConfig, TrainReport, condition, cpu,
    in_cloud_frame, names, optimizer, prepare_views, set_lr,
};
use crate::conditioning::{PreparedCloud, condition_row, control_point_targets, grasp_features};
use crate::error::ModelError;
use crate::geometry::PANDA_CONTROL_POINTS;
use crate::loss::{control_point_l1, control_points_tensor, kl_divergence};
use crate::nets::cvae::Conditioning;
use crate::nets::{BatchGrouping, Cvae, CvaeConfig, GroupingSample};
use crate::task::Task;
use crate::training_set::TrainingSet;
use crate::weights::{self, build_cvae_seeded};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SamplerTrainConfig {
    pub model: CvaeConfig,
    pub training: TrainConfig,
    /// KL weight beta (the paper: 1e-2).
    pub beta: f64,
    /// Epochs over which the training loss's KL weight ramps linearly from 0 to `beta`
    /// (0: `beta` from the first step). A warm-up lets the encoder put information in z
    /// before the KL term pulls it to the prior, the usual guard against a collapsed
    /// posterior. Validation always uses `beta`, so its losses compare across configs.
    pub beta_warmup_epochs: f64,
}

impl Default for SamplerTrainConfig {
    fn default() -> Self {
        Self {
            model: CvaeConfig::small(),
            training: TrainConfig::default(),
            beta: 1e-2,
            beta_warmup_epochs: 0.0,
        }
    }
}

impl SamplerTrainConfig {
    /// The KL weight of training step `step` (0-based) with `steps_per_epoch` steps.
    pub fn beta_at(&self, step: usize, steps_per_epoch: usize) -> f64 {
        let warmup = self.beta_warmup_epochs * steps_per_epoch as f64;
        if warmup <= 0.0 {
            self.beta
        } else {
            self.beta * ((step + 1) as f64 / warmup).min(1.0)
        }
    }
}

/// Loss terms of one batch (means over the batch).
struct BatchLoss {
    total: Tensor,
    reconstruction: f64,
}

fn batch_loss<R: Rng>(
    net: &Cvae,
    items: &[Conditioned],
    views: &[Vec<PreparedCloud>],
    beta: f64,
    rng: &mut R,
) -> Result<BatchLoss, ModelError> {
    let dev = cpu();
    let m = items.len();
    let scale = net.config().backbone.global_scale;
    let samples: Vec<GroupingSample<'_>> = items
        .iter()
        .map(|c| GroupingSample {
            grouping: &views[c.view.0][c.view.1].grouping,
            cloud: &c.cloud,
            prefix: &[],
        })
        .collect();
    let g = BatchGrouping::new(&net.config().backbone, &samples, &dev)?;
    let clouds: Vec<&[nalgebra::Point3<f32>]> = items.iter().map(|c| c.cloud.as_slice()).collect();
    let pos = g.positions(None, &BatchGrouping::clouds_tensor(&clouds, &dev)?)?;
    let gf: Vec<f32> = items
        .iter()
        .flat_map(|c| grasp_features(&c.grasp, scale))
        .collect();
    let gf = Tensor::from_vec(gf, (m, 7), &dev)?;
    let rows: Vec<Vec<f32>> = items
        .iter()
        .map(|c| condition_row(&net.config().condition, c.alpha, &c.grasp.approach()))
        .collect();
    let cond = net.condition_tensor(&rows, &dev)?;
    let (mu, logvar) = net.encode(&g, &pos, &gf, &cond)?;
    // Reparameterisation: z = mu + sigma * eps.
    let eps: Vec<f32> = (0..m * net.config().latent)
        .map(|_| rng.sample(StandardNormal))
        .collect();
    let eps = Tensor::from_vec(eps, mu.shape(), &dev)?;
    let z = (&mu + (logvar.affine(0.5, 0.0)?.exp()? * eps)?)?;
    let d = net.decode(&g, &pos, &z, &cond)?;
    let pred = control_points_tensor(&d.quaternion, &d.translation, &PANDA_CONTROL_POINTS)?;
    let grasps: Vec<_> = items.iter().map(|c| c.grasp).collect();
    let (a, b) = control_point_targets(&grasps);
    let ta = Tensor::from_vec(a, (m, 6, 3), &dev)?;
    let tb = Tensor::from_vec(b, (m, 6, 3), &dev)?;
    let rec = control_point_l1(&pred, &ta, &tb)?.mean_all()?;
    let kl = kl_divergence(&mu, &logvar)?.mean_all()?;
    let total = (&rec + (kl * beta)?)?;
    Ok(BatchLoss {
        reconstruction: rec.to_scalar::<f32>()? as f64,
        total,
    })
}

/// One training example for `mode` (the same RNG draws as before the baselines
/// existed when `Alpha`).
#[allow(clippy::too_many_arguments)]
fn label<R: Rng>(
    mode: &Conditioning,
    set: &TrainingSet,
    object: usize,
    slot: usize,
    views: &[Vec<PreparedCloud>],
    grasp_index: usize,
    alpha_max: f64,
    rng: &mut R,
) -> Conditioned {
    let grasp = &set.objects[object].grasps[grasp_index];
    match mode {
        Conditioning::Alpha => condition(set, object, slot, views, grasp, alpha_max, rng),
        Conditioning::Unconditioned | Conditioning::Bins(_) => {
            in_cloud_frame(set, object, slot, views, grasp, rng)
        }
    }
}

/// (object, grasp index) of every positive of the given objects.
fn positives(set: &TrainingSet, objects: &[usize]) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    for (slot, &o) in objects.iter().enumerate() {
        for (gi, ok) in set.objects[o].success.iter().enumerate() {
            if *ok {
                out.push((slot, o, gi));
            }
        }
    }
    out
}

/// Train the sampler on `set`, writing checkpoints into `out`. With `resume`, a
/// checkpoint with the same configuration in `out` is continued.
pub fn train_sampler(
    set: &TrainingSet,
    config: &SamplerTrainConfig,
    out: &Path,
    resume: bool,
    task: &dyn Task,
) -> Result<TrainReport, ModelError> {
    let tc = &config.training;
    tc.validate()?;
    config.model.backbone.validate()?;
    set.validate()?;
    let (train_idx, mut val_idx) = set.split(tc.validation_fraction, tc.seed);
    if val_idx.is_empty() {
        // A single object: validate on its own grasps with fresh cone labels.
        val_idx = train_idx.clone();
    }
    let train_pos = positives(set, &train_idx);
    let val_pos = positives(set, &val_idx);
    if train_pos.is_empty() {
        return Err(ModelError::BadTrainingSet(
            "the training objects have no successful grasps".into(),
        ));
    }
    let train_views = prepare_views(set, &train_idx, &config.model.backbone, task)?;
    let val_views = prepare_views(set, &val_idx, &config.model.backbone, task)?;

    let dev = cpu();
    let (net, mut varmap) = build_cvae_seeded(&config.model, &dev, tc.seed)?;
    let cfg_json =
        serde_json::to_value(config).map_err(|e| ModelError::BadConfig(e.to_string()))?;
    let ckpt = Checkpoint {
        dir: out,
        weights: weights::SAMPLER_WEIGHTS,
        config: weights::SAMPLER_CONFIG,
        recipe: weights::SAMPLER_RECIPE,
        state: "sampler_state.json",
    };
    let mut state = ckpt.start(&cfg_json, &mut varmap, resume)?;
    let mut opt = optimizer(&varmap, tc)?;
    let alpha_max = tc.alpha_max_deg.to_radians();
    let per_epoch = if tc.samples_per_epoch == 0 {
        train_pos.len()
    } else {
        tc.samples_per_epoch
    };
    let steps_per_epoch = per_epoch.div_ceil(tc.batch_size);
    let total_steps = steps_per_epoch * tc.epochs;

    // A fixed validation set: the same cone labels every epoch.
    let mut vrng = tc.validation_rng();
    let val_items: Vec<Conditioned> = (0..tc.validation_samples.min(val_pos.len().max(1) * 4))
        .filter_map(|_| {
            let &(slot, o, gi) = val_pos.get(vrng.random_range(0..val_pos.len().max(1)))?;
            Some(label(
                &config.model.condition,
                set,
                o,
                slot,
                &val_views,
                gi,
                alpha_max,
                &mut vrng,
            ))
        })
        .collect();

    for epoch in state.epochs_done..tc.epochs {
        let t0 = Clock::start();
        let mut rng = tc.epoch_rng(epoch);
        let mut order: Vec<usize> = (0..train_pos.len()).collect();
        order.shuffle(&mut rng);
        let picks: Vec<usize> = (0..per_epoch).map(|i| order[i % order.len()]).collect();
        let mut sum = 0.0;
        let mut lr = tc.lr_at(epoch * steps_per_epoch, total_steps);
        for (bi, batch) in picks.chunks(tc.batch_size).enumerate() {
            let step = epoch * steps_per_epoch + bi;
            lr = tc.lr_at(step, total_steps);
            set_lr(&mut opt, lr);
            let items: Vec<Conditioned> = batch
                .iter()
                .map(|&k| {
                    let (slot, o, gi) = train_pos[k];
                    label(
                        &config.model.condition,
                        set,
                        o,
                        slot,
                        &train_views,
                        gi,
                        alpha_max,
                        &mut rng,
                    )
                })
                .collect();
            let beta = config.beta_at(step, steps_per_epoch);
            let loss = batch_loss(&net, &items, &train_views, beta, &mut rng)?;
            opt.backward_step(&loss.total)?;
            sum += loss.total.to_scalar::<f32>()? as f64 * batch.len() as f64;
            task.checkpoint(
                0.05 + 0.95 * (step + 1) as f64 / total_steps as f64,
                &format!(
                    "sampler epoch {}/{} loss {:.4} (rec {:.4})",
                    epoch + 1,
                    tc.epochs,
                    loss.total.to_scalar::<f32>()?,
                    loss.reconstruction
                ),
            )?;
        }
        let mut vsum = 0.0;
        let mut eps_rng = tc.validation_rng();
        for chunk in val_items.chunks(tc.batch_size) {
            let l = batch_loss(&net, chunk, &val_views, config.beta, &mut eps_rng)?;
            vsum += l.total.to_scalar::<f32>()? as f64 * chunk.len() as f64;
        }
        let record = EpochRecord {
            epoch: epoch + 1,
            train_loss: sum / picks.len().max(1) as f64,
            validation_loss: vsum / val_items.len().max(1) as f64,
            learning_rate: lr,
            seconds: t0.seconds(),
            validation_auc: None,
            validation_accuracy: None,
        };
        task.progress(
            0.05 + 0.95 * ((epoch + 1) * steps_per_epoch) as f64 / total_steps as f64,
            &format!(
                "sampler epoch {} train {:.4} val {:.4}",
                epoch + 1,
                record.train_loss,
                record.validation_loss
            ),
        );
        state.history.push(record);
        state.epochs_done = epoch + 1;
        state.elapsed_s += t0.seconds();
        ckpt.save(&varmap, &cfg_json, &set.recipe, &state)?;
    }
    Ok(TrainReport {
        epochs: state.history.clone(),
        elapsed_s: state.elapsed_s,
        train_objects: names(set, &train_idx),
        validation_objects: names(set, &val_idx),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conditioning::ApproachBins;
    use crate::geometry::Grasp;
    use crate::nets::PointNet2Config;
    use crate::task::Silent;
    use crate::training_set::{TrainingObject, View};
    use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
    use rand::SeedableRng;

    #[test]
    fn kl_weight_ramps_over_the_warmup_then_stays() {
        let mut c = SamplerTrainConfig::default();
        assert_eq!(c.beta_at(0, 10), c.beta);
        c.beta_warmup_epochs = 2.0;
        assert!((c.beta_at(0, 10) - c.beta / 20.0).abs() < 1e-15);
        assert!((c.beta_at(9, 10) - c.beta / 2.0).abs() < 1e-15);
        assert_eq!(c.beta_at(19, 10), c.beta);
        assert_eq!(c.beta_at(500, 10), c.beta);
        // Configs written before the field existed read as no warm-up.
        let old: SamplerTrainConfig = serde_json::from_str(r#"{"beta": 0.02}"#).unwrap();
        assert_eq!(old.beta_warmup_epochs, 0.0);
        assert_eq!(old.beta_at(0, 10), 0.02);
    }

    /// One object seen by a camera that is rotated and moved, with one grasp.
    fn set() -> TrainingSet {
        let cloud: Vec<Point3<f32>> = (0..200)
            .map(|i| {
                let t = i as f32 * 0.1;
                Point3::new(
                    0.3 + 0.03 * t.sin(),
                    -0.1 + 0.02 * t.cos(),
                    0.8 + 0.001 * i as f32,
                )
            })
            .collect();
        let camera_from_object =
            Isometry3::new(Vector3::new(0.3, -0.1, 0.8), Vector3::new(0.4, -1.1, 0.2));
        let grasp = Grasp::new(
            UnitQuaternion::from_euler_angles(0.3, 1.0, -0.4),
            Vector3::new(0.01, 0.02, 0.1),
        );
        TrainingSet {
            objects: vec![TrainingObject {
                name: "o".into(),
                views: vec![View {
                    cloud,
                    camera_from_object,
                }],
                grasps: vec![grasp],
                success: vec![true],
                hard_negatives: Vec::new(),
            }],
            recipe: serde_json::Value::Null,
        }
    }

    #[test]
    fn each_mode_labels_the_grasp_in_its_frame() {
        let set = set();
        let backbone = PointNet2Config::small();
        let views = prepare_views(&set, &[0], &backbone, &Silent).unwrap();
        let view = &views[0][0];
        let g_cam =
            set.objects[0].grasps[0].transformed_by(&set.objects[0].views[0].camera_from_object);
        let bins = ApproachBins { yaw: 8, pitch: 4 };
        for mode in [Conditioning::Unconditioned, Conditioning::Bins(bins)] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let c = label(&mode, &set, 0, 0, &views, 0, 1.0, &mut rng);
            // No rotation, only the centroid removed; the cloud is the centred view.
            assert!((c.grasp.position - (g_cam.position - view.centroid)).norm() < 1e-12);
            assert!(c.grasp.rotation.angle_to(&g_cam.rotation) < 1e-12);
            assert_eq!(c.cloud, view.points);
            let row = condition_row(&mode, c.alpha, &c.grasp.approach());
            match mode {
                Conditioning::Bins(b) => {
                    assert_eq!(row, b.one_hot(b.bin_of(&g_cam.approach())));
                }
                _ => assert!(row.is_empty()),
            }
        }
        // Alpha: Algorithm 1's cone label, the grasp inside the cone around -y.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let c = label(&Conditioning::Alpha, &set, 0, 0, &views, 0, 1.0, &mut rng);
        assert!(c.alpha > 0.0 && c.alpha <= 1.0);
        let cos = c.grasp.approach().dot(&-Vector3::y());
        assert!(cos >= c.alpha.cos() - 1e-9);
        assert_eq!(
            condition_row(&Conditioning::Alpha, c.alpha, &c.grasp.approach()),
            vec![c.alpha as f32]
        );
    }
}
