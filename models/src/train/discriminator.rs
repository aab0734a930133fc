//! Training the discriminator on positives, perturbed hard negatives and simulated
//! failures (about 30/40/30, as in the 6-DoF GraspNet reference code).
//!
//! Hard negatives come from the training set's `hard_negatives` and, when a
//! [`GraspLabeler`] is given, from perturbing positives once before training
//! (translation up to 3 cm per axis, rotation up to 0.6 rad) and keeping the
//! perturbations the labeller calls failures. When a pool is empty its share is
//! spread over the others.
//!
//! Optionally ([`ProposalConfig`]) a fourth pool holds the grasps the trained CAPGrasp
//! sampler itself proposes on the training objects, plus one refinement-sized
//! perturbation of each (Metropolis-Hastings' proposal distribution), all labelled by
//! simulation. Those are exactly the grasps the discriminator ranks and refines at
//! inference; without them it only learns to tell dataset positives from far-off
//! perturbations and dataset failures, and its ranking of the sampler's output (what
//! the top-10 figure and refinement depend on) is much weaker than its overall AUC.
//!
//! With [`ProposalConfig::refined_by`] the pool also holds what constrained refinement
//! under an earlier discriminator returns for the same cones (the grasps CR ranks).
//! Refinement climbs to the states that critic overrates most, so those labelled end
//! points are the errors a successor most needs to see: one round of training the
//! critic on its own search's results.

use std::path::Path;

use candle_core::Tensor;
use candle_nn::Optimizer;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::common::{
    Checkpoint, Conditioned, EpochRecord, TrainConfig, TrainReport, condition, cpu, names,
    optimizer, perturb, prepare_views, set_lr,
};
use crate::conditioning::{PreparedCloud, control_point_shape, control_points_f32};
use crate::error::ModelError;
use crate::geometry::Grasp;
use crate::loss::bce_with_logits;
use crate::metrics::{accuracy, roc_auc};
use crate::nets::pointnet2::points_tensor;
use crate::nets::{BatchGrouping, Discriminator, DiscriminatorConfig, GroupingSample};
use crate::task::Task;
use crate::training_set::TrainingSet;
use crate::weights::{self, build_discriminator_seeded};

/// Labels grasps of `set.objects[object]` (object frame) by simulation: true = success.
pub trait GraspLabeler: Sync {
    fn label(&self, object: usize, grasps: &[Grasp]) -> Vec<bool>;
}

/// Shares of the three sample kinds per batch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleMix {
    pub positives: f64,
    pub hard_negatives: f64,
    pub failures: f64,
    /// The sampler's own labelled proposals (needs [`DiscriminatorTrainConfig::proposals`]).
    #[serde(default)]
    pub proposals: f64,
}

impl Default for SampleMix {
    fn default() -> Self {
        Self {
            positives: 0.3,
            hard_negatives: 0.4,
            failures: 0.3,
            proposals: 0.0,
        }
    }
}

/// Where and how many of the sampler's own proposals to label per training object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProposalConfig {
    /// A weights folder with a CAPGrasp (alpha-conditioned) sampler, relative to the
    /// working directory; its fingerprint goes into the data recipe.
    pub sampler: std::path::PathBuf,
    /// Cones per object: a random view, a uniform random axis, alpha ~ U(0, alpha_max].
    pub cones_per_object: usize,
    pub grasps_per_cone: usize,
    /// One perturbation of each proposal, with refinement's proposal bounds.
    pub perturb_translation: f64,
    pub perturb_rotation: f64,
    /// A weights folder with a discriminator: each cone's proposals are also drawn
    /// through constrained refinement under it (with `refine` and the default
    /// ranking, as `capgrasp sample --refine constrained` does), and the refined grasps
    /// are labelled too. Relative to the working directory; its fingerprint goes into
    /// the data recipe. Absent: raw proposals only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined_by: Option<std::path::PathBuf>,
    /// The refinement settings `refined_by`'s chains run with (recorded, so that a
    /// later change of the defaults does not change what a config reproduces).
    pub refine: crate::refine::RefineConfig,
}

impl Default for ProposalConfig {
    fn default() -> Self {
        let refine = crate::refine::RefineConfig::default();
        Self {
            sampler: crate::weights::default_weights_dir(),
            cones_per_object: 8,
            grasps_per_cone: 16,
            perturb_translation: refine.mh_translation,
            perturb_rotation: refine.mh_rotation,
            refined_by: None,
            refine: refine.clone(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DiscriminatorTrainConfig {
    pub model: DiscriminatorConfig,
    pub training: TrainConfig,
    pub mix: SampleMix,
    /// Perturbation bounds for labeller-made hard negatives.
    pub perturb_translation: f64,
    pub perturb_rotation: f64,
    /// Perturbed positives labelled per object (with a labeller).
    pub perturbed_per_object: usize,
    /// Label the sampler's own proposals (with a labeller); `mix.proposals` weighs them.
    pub proposals: Option<ProposalConfig>,
}

impl Default for DiscriminatorTrainConfig {
    fn default() -> Self {
        Self {
            model: DiscriminatorConfig::small(),
            training: TrainConfig::default(),
            mix: SampleMix::default(),
            perturb_translation: 0.03,
            perturb_rotation: 0.6,
            perturbed_per_object: 100,
            proposals: None,
        }
    }
}

/// One labelled example: (slot in the split, object index, grasp in the object frame,
/// success).
type Item = (usize, usize, Grasp, bool);

/// Pools of one side of the split: positives, hard negatives, failures, proposals.
struct Pools {
    pools: [Vec<Item>; 4],
}

/// The sampler whose proposals get labelled.
struct Proposer<'a> {
    cvae: crate::nets::Cvae,
    /// The sampler's CVAE with [`ProposalConfig::refined_by`]'s discriminator.
    refiner: Option<crate::sampler::Sampler>,
    config: &'a ProposalConfig,
}

impl Proposer<'_> {
    /// Proposals for `obj` plus one perturbation of each (and, with a refiner, the
    /// constrained refinement of a fresh draw for the same cone), object frame.
    fn propose<R: Rng>(
        &self,
        obj: &crate::training_set::TrainingObject,
        alpha_max: f64,
        rng: &mut R,
    ) -> Result<Vec<Grasp>, ModelError> {
        let cfg = self.config;
        let mut out = Vec::with_capacity(2 * cfg.cones_per_object * cfg.grasps_per_cone);
        for _ in 0..cfg.cones_per_object {
            let view = &obj.views[rng.random_range(0..obj.views.len())];
            let axis = crate::refine::random_unit_vector(rng).into_inner();
            // (0, alpha_max]: 1 - U[0, 1) is in (0, 1].
            let alpha = alpha_max * (1.0 - rng.random::<f64>());
            let cone = crate::geometry::Cone::new(axis, alpha)?;
            let object_from_camera = view.camera_from_object.inverse();
            let in_camera = crate::sampler::propose_in_cone(
                &self.cvae,
                &view.cloud,
                &cone,
                cfg.grasps_per_cone,
                rng.random(),
            )?;
            for g in in_camera {
                let g = g.transformed_by(&object_from_camera);
                out.push(g);
                out.push(perturb(
                    &g,
                    cfg.perturb_translation,
                    cfg.perturb_rotation,
                    rng,
                ));
            }
            if let Some(refiner) = &self.refiner {
                let refined = refiner.sample(
                    &view.cloud,
                    &cone,
                    cfg.grasps_per_cone,
                    crate::sampler::RefineMode::Constrained,
                    rng.random(),
                    &crate::task::Silent,
                )?;
                out.extend(
                    refined
                        .grasps
                        .iter()
                        .map(|s| s.grasp.transformed_by(&object_from_camera)),
                );
            }
        }
        Ok(out)
    }
}

impl Pools {
    fn new(
        set: &TrainingSet,
        objects: &[usize],
        labeler: Option<&dyn GraspLabeler>,
        proposer: Option<&Proposer<'_>>,
        cfg: &DiscriminatorTrainConfig,
        task: &dyn Task,
    ) -> Result<Self, ModelError> {
        let mut pools: [Vec<Item>; 4] = Default::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.training.seed ^ 0x4E6A);
        let mut prng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.training.seed ^ 0x9B0F);
        let alpha_max = cfg.training.alpha_max_deg.to_radians();
        for (slot, &o) in objects.iter().enumerate() {
            let obj = &set.objects[o];
            pools[0].extend(obj.positives().map(|g| (slot, o, *g, true)));
            pools[2].extend(obj.failures().map(|g| (slot, o, *g, false)));
            pools[1].extend(obj.hard_negatives.iter().map(|g| (slot, o, *g, false)));
            let Some(l) = labeler else { continue };
            task.checkpoint(0.0, &format!("labelling perturbed grasps of {}", obj.name))?;
            let pos: Vec<Grasp> = obj.positives().copied().collect();
            if !pos.is_empty() {
                let perturbed: Vec<Grasp> = (0..cfg.perturbed_per_object)
                    .map(|i| {
                        perturb(
                            &pos[i % pos.len()],
                            cfg.perturb_translation,
                            cfg.perturb_rotation,
                            &mut rng,
                        )
                    })
                    .collect();
                let labels = l.label(o, &perturbed);
                for (g, ok) in perturbed.iter().zip(labels) {
                    if !ok {
                        pools[1].push((slot, o, *g, false));
                    }
                }
            }
            if let Some(p) = proposer
                && !obj.views.is_empty()
            {
                task.checkpoint(0.0, &format!("labelling sampler proposals on {}", obj.name))?;
                let proposals = p.propose(obj, alpha_max, &mut prng)?;
                let labels = l.label(o, &proposals);
                pools[3].extend(
                    proposals
                        .iter()
                        .zip(labels)
                        .map(|(g, ok)| (slot, o, *g, ok)),
                );
            }
        }
        Ok(Self { pools })
    }

    /// Draw one (slot, object, grasp, label) by the mix.
    fn draw<R: Rng>(&self, mix: &SampleMix, rng: &mut R) -> Option<Item> {
        let w = [
            mix.positives,
            mix.hard_negatives,
            mix.failures,
            mix.proposals,
        ];
        let total: f64 = (0..4)
            .filter(|&k| !self.pools[k].is_empty())
            .map(|k| w[k].max(0.0))
            .sum();
        if total <= 0.0 {
            return None;
        }
        let mut u = rng.random::<f64>() * total;
        let mut kind = None;
        for (k, pool) in self.pools.iter().enumerate() {
            if pool.is_empty() {
                continue;
            }
            kind = Some(k);
            if u < w[k].max(0.0) {
                break;
            }
            u -= w[k].max(0.0);
        }
        let k = kind?;
        Some(self.pools[k][rng.random_range(0..self.pools[k].len())])
    }

    /// Positives, negatives (hard negatives + failures + failed proposals), proposals.
    fn sizes(&self) -> [usize; 4] {
        [
            self.pools[0].len(),
            self.pools[1].len(),
            self.pools[2].len(),
            self.pools[3].len(),
        ]
    }
}

fn logits(
    net: &Discriminator,
    items: &[(Conditioned, bool)],
    views: &[Vec<PreparedCloud>],
) -> Result<Tensor, ModelError> {
    let dev = cpu();
    let prefix: Vec<Vec<nalgebra::Point3<f32>>> = items
        .iter()
        .map(|(c, _)| control_points_f32(&c.grasp))
        .collect();
    let samples: Vec<GroupingSample<'_>> = items
        .iter()
        .zip(&prefix)
        .map(|((c, _), p)| GroupingSample {
            grouping: &views[c.view.0][c.view.1].grouping,
            cloud: &c.cloud,
            prefix: p,
        })
        .collect();
    let g = BatchGrouping::with_rigid_prefix(
        &net.config().backbone,
        &samples,
        &control_point_shape(),
        &dev,
    )?;
    let clouds: Vec<&[nalgebra::Point3<f32>]> =
        items.iter().map(|(c, _)| c.cloud.as_slice()).collect();
    let pos = g.positions(
        Some(&points_tensor(&prefix, &dev)?),
        &BatchGrouping::clouds_tensor(&clouds, &dev)?,
    )?;
    Ok(net.forward(&g, &pos)?)
}

fn labels_tensor(items: &[(Conditioned, bool)]) -> Result<Tensor, ModelError> {
    let v: Vec<f32> = items
        .iter()
        .map(|(_, l)| if *l { 1.0 } else { 0.0 })
        .collect();
    Ok(Tensor::from_vec(v, items.len(), &cpu())?)
}

/// Train the discriminator on `set`, writing checkpoints into `out`.
pub fn train_discriminator(
    set: &TrainingSet,
    config: &DiscriminatorTrainConfig,
    labeler: Option<&dyn GraspLabeler>,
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
        val_idx = train_idx.clone();
    }
    let dev = cpu();
    let mut recipe = set.recipe.clone();
    let proposer = match &config.proposals {
        None => None,
        Some(pc) => {
            if labeler.is_none() {
                return Err(ModelError::BadConfig(
                    "proposals need a simulator to label them: train on a generated dataset (not an imported one)".into(),
                ));
            }
            if pc.cones_per_object == 0 || pc.grasps_per_cone == 0 {
                return Err(ModelError::BadConfig(
                    "proposals: cones_per_object and grasps_per_cone must be at least 1".into(),
                ));
            }
            let cvae = weights::load_cvae(&pc.sampler, &dev)?;
            let fingerprint =
                crate::sampler::fingerprint_of(&[pc.sampler.join(weights::SAMPLER_WEIGHTS)])?;
            // The dataset's recipe, with what else this run draws on beside it.
            let mut r = match recipe {
                serde_json::Value::Object(map) => map,
                other => serde_json::Map::from_iter([("dataset".to_string(), other)]),
            };
            r.insert(
                "proposal_sampler".into(),
                serde_json::json!({"dir": pc.sampler, "sha256_12": fingerprint}),
            );
            let refiner = match &pc.refined_by {
                None => None,
                Some(dir) => {
                    let mut refiner = crate::sampler::Sampler::load_split(&pc.sampler, dir)?;
                    refiner.refine = pc.refine.clone();
                    let critic =
                        crate::sampler::fingerprint_of(
                            &[dir.join(weights::DISCRIMINATOR_WEIGHTS)],
                        )?;
                    r.insert(
                        "proposal_refiner".into(),
                        serde_json::json!({"dir": dir, "sha256_12": critic}),
                    );
                    Some(refiner)
                }
            };
            recipe = serde_json::Value::Object(r);
            Some(Proposer {
                cvae,
                refiner,
                config: pc,
            })
        }
    };
    let train_pools = Pools::new(set, &train_idx, labeler, proposer.as_ref(), config, task)?;
    let val_pools = Pools::new(set, &val_idx, labeler, proposer.as_ref(), config, task)?;
    let [p, h, f, q] = train_pools.sizes();
    let q_pos = train_pools.pools[3].iter().filter(|i| i.3).count();
    task.progress(
        0.05,
        &format!(
            "discriminator pools: {p} positives, {h} hard negatives, {f} failures, {q} proposals ({q_pos} successful)"
        ),
    );
    if p + q_pos == 0 || h + f + (q - q_pos) == 0 {
        return Err(ModelError::BadTrainingSet(format!(
            "the discriminator needs successes and failures: {p} positives, {h} hard negatives, {f} failures"
        )));
    }
    let train_views = prepare_views(set, &train_idx, &config.model.backbone, task)?;
    let val_views = prepare_views(set, &val_idx, &config.model.backbone, task)?;

    let (net, mut varmap) = build_discriminator_seeded(&config.model, &dev, tc.seed)?;
    let cfg_json =
        serde_json::to_value(config).map_err(|e| ModelError::BadConfig(e.to_string()))?;
    let ckpt = Checkpoint {
        dir: out,
        weights: weights::DISCRIMINATOR_WEIGHTS,
        config: weights::DISCRIMINATOR_CONFIG,
        recipe: weights::DISCRIMINATOR_RECIPE,
        state: "discriminator_state.json",
    };
    let mut state = ckpt.start(&cfg_json, &mut varmap, resume)?;
    let mut opt = optimizer(&varmap, tc)?;
    let alpha_max = tc.alpha_max_deg.to_radians();
    let per_epoch = if tc.samples_per_epoch == 0 {
        p + h + f + q
    } else {
        tc.samples_per_epoch
    };
    let steps_per_epoch = per_epoch.div_ceil(tc.batch_size);
    let total_steps = steps_per_epoch * tc.epochs;

    let mut vrng = tc.validation_rng();
    let val_items: Vec<(Conditioned, bool)> = (0..tc.validation_samples)
        .filter_map(|_| {
            let (slot, o, g, l) = val_pools.draw(&config.mix, &mut vrng)?;
            Some((
                condition(set, o, slot, &val_views, &g, alpha_max, &mut vrng),
                l,
            ))
        })
        .collect();

    for epoch in state.epochs_done..tc.epochs {
        let t0 = super::common::Clock::start();
        let mut rng = tc.epoch_rng(epoch);
        let mut sum = 0.0;
        let mut count = 0usize;
        let mut lr = tc.lr_at(epoch * steps_per_epoch, total_steps);
        for bi in 0..steps_per_epoch {
            let step = epoch * steps_per_epoch + bi;
            lr = tc.lr_at(step, total_steps);
            set_lr(&mut opt, lr);
            let m = tc.batch_size.min(per_epoch - bi * tc.batch_size);
            let items: Vec<(Conditioned, bool)> = (0..m)
                .filter_map(|_| {
                    let (slot, o, g, l) = train_pools.draw(&config.mix, &mut rng)?;
                    Some((
                        condition(set, o, slot, &train_views, &g, alpha_max, &mut rng),
                        l,
                    ))
                })
                .collect();
            let loss = bce_with_logits(
                &logits(&net, &items, &train_views)?,
                &labels_tensor(&items)?,
            )?;
            opt.backward_step(&loss)?;
            let l = loss.to_scalar::<f32>()? as f64;
            sum += l * items.len() as f64;
            count += items.len();
            task.checkpoint(
                0.05 + 0.95 * (step + 1) as f64 / total_steps as f64,
                &format!(
                    "discriminator epoch {}/{} loss {l:.4}",
                    epoch + 1,
                    tc.epochs
                ),
            )?;
        }
        let mut vsum = 0.0;
        let mut scores = Vec::with_capacity(val_items.len());
        for chunk in val_items.chunks(tc.batch_size) {
            let lg = logits(&net, chunk, &val_views)?;
            vsum += bce_with_logits(&lg, &labels_tensor(chunk)?)?.to_scalar::<f32>()? as f64
                * chunk.len() as f64;
            let probs: Vec<f32> = lg
                .to_vec1::<f32>()?
                .iter()
                .map(|x| 1.0 / (1.0 + (-x).exp()))
                .collect();
            scores.extend(probs);
        }
        let labels: Vec<bool> = val_items.iter().map(|(_, l)| *l).collect();
        let record = EpochRecord {
            epoch: epoch + 1,
            train_loss: sum / count.max(1) as f64,
            validation_loss: vsum / val_items.len().max(1) as f64,
            learning_rate: lr,
            seconds: t0.seconds(),
            validation_auc: roc_auc(&scores, &labels),
            validation_accuracy: Some(accuracy(&scores, &labels)),
        };
        task.progress(
            0.05 + 0.95 * ((epoch + 1) * steps_per_epoch) as f64 / total_steps as f64,
            &format!(
                "discriminator epoch {} train {:.4} val {:.4} auc {:.3}",
                epoch + 1,
                record.train_loss,
                record.validation_loss,
                record.validation_auc.unwrap_or(f64::NAN)
            ),
        );
        state.history.push(record);
        state.epochs_done = epoch + 1;
        state.elapsed_s += t0.seconds();
        ckpt.save(&varmap, &cfg_json, &recipe, &state)?;
    }
    Ok(TrainReport {
        epochs: state.history.clone(),
        elapsed_s: state.elapsed_s,
        train_objects: names(set, &train_idx),
        validation_objects: names(set, &val_idx),
    })
}
