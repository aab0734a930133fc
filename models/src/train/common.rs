//! Pieces shared by both trainers.

use std::path::Path;
use std::time::Instant;

use candle_core::Device;
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::conditioning::{PreparedCloud, grasp_in_camera, sample_cone_label};
use crate::error::ModelError;
use crate::geometry::{ApproachSpace, Grasp};
use crate::nets::PointNet2Config;
use crate::task::Task;
use crate::training_set::TrainingSet;
use crate::weights;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    Cosine,
    Linear,
}

/// Optimiser, schedule and data-sampling settings common to both trainers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
    pub schedule: LrSchedule,
    pub seed: u64,
    /// Fraction of OBJECTS held out for validation.
    pub validation_fraction: f64,
    /// Training samples per epoch (0: one per positive grasp of the training objects).
    pub samples_per_epoch: usize,
    /// Validation samples per epoch (fixed across epochs).
    pub validation_samples: usize,
    /// alpha_max of Algorithm 1, degrees.
    pub alpha_max_deg: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 20,
            batch_size: 32,
            learning_rate: 2e-3,
            weight_decay: 1e-4,
            schedule: LrSchedule::Cosine,
            seed: 0,
            validation_fraction: 0.2,
            samples_per_epoch: 0,
            validation_samples: 256,
            alpha_max_deg: 90.0,
        }
    }
}

impl TrainConfig {
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |s: &str| Err(ModelError::BadConfig(s.into()));
        if self.epochs == 0 || self.batch_size == 0 {
            return bad("epochs and batch_size must be positive");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate must be positive");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad("weight_decay must be >= 0");
        }
        if !(self.alpha_max_deg > 0.0 && self.alpha_max_deg <= 180.0) {
            return bad("alpha_max_deg must be in (0, 180]");
        }
        if !(0.0..0.9).contains(&self.validation_fraction) {
            return bad("validation_fraction must be in [0, 0.9)");
        }
        Ok(())
    }

    /// Learning rate at `step` of `total` (annealed to 0 at the end).
    pub fn lr_at(&self, step: usize, total: usize) -> f64 {
        let t = step as f64 / total.max(1) as f64;
        match self.schedule {
            LrSchedule::Cosine => {
                self.learning_rate * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
            LrSchedule::Linear => self.learning_rate * (1.0 - t),
        }
    }

    pub(crate) fn epoch_rng(&self, epoch: usize) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(
            self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (epoch as u64 + 1),
        )
    }

    pub(crate) fn validation_rng(&self) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.seed ^ 0xA11D_A7E5)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    pub epoch: usize,
    pub train_loss: f64,
    pub validation_loss: f64,
    pub learning_rate: f64,
    pub seconds: f64,
    /// Discriminator only: validation ROC AUC and accuracy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_auc: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_accuracy: Option<f64>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    pub epochs: Vec<EpochRecord>,
    pub elapsed_s: f64,
    pub train_objects: Vec<String>,
    pub validation_objects: Vec<String>,
}

/// Every view of the chosen objects, prepared for a backbone (in parallel).
pub(crate) fn prepare_views(
    set: &TrainingSet,
    objects: &[usize],
    backbone: &PointNet2Config,
    task: &dyn Task,
) -> Result<Vec<Vec<PreparedCloud>>, ModelError> {
    let mut out = Vec::with_capacity(objects.len());
    for (k, chunk) in objects.chunks(16).enumerate() {
        task.checkpoint(
            (k * 16) as f64 / objects.len().max(1) as f64 * 0.05,
            "preparing training clouds",
        )?;
        let part: Result<Vec<Vec<PreparedCloud>>, ModelError> = chunk
            .par_iter()
            .map(|&o| {
                set.objects[o]
                    .views
                    .iter()
                    .map(|v| PreparedCloud::new(backbone, &v.cloud))
                    .collect()
            })
            .collect();
        out.extend(part?);
    }
    Ok(out)
}

/// One conditional training example in the approach space (Algorithm 1, lines 4-8).
pub(crate) struct Conditioned {
    pub view: (usize, usize),
    pub cloud: Vec<Point3<f32>>,
    pub grasp: Grasp,
    pub alpha: f64,
}

/// Label a grasp of object `slot` on the fly: random view, centred, random alpha and
/// v_A on the cap around its approach, everything rotated into that approach space.
pub(crate) fn condition<R: Rng>(
    set: &TrainingSet,
    object: usize,
    slot: usize,
    views: &[Vec<PreparedCloud>],
    grasp: &Grasp,
    alpha_max: f64,
    rng: &mut R,
) -> Conditioned {
    let vi = rng.random_range(0..views[slot].len());
    let view = &views[slot][vi];
    let g_cam = grasp_in_camera(&set.objects[object].views[vi].camera_from_object, grasp);
    let (alpha, v_a) = sample_cone_label(&g_cam.approach(), alpha_max, rng);
    let space = ApproachSpace::new(&v_a);
    Conditioned {
        view: (slot, vi),
        cloud: view.in_approach_space(&space),
        grasp: view.grasp_to_approach(&space, &g_cam),
        alpha,
    }
}

/// Label a grasp of object `slot` for the unconditioned (6-DoF GraspNet) and binned
/// (GoNet) CVAEs: random view, centred cloud and grasp in that view's camera frame, no
/// cone and no rotation. `alpha` is 0 (unused by those conditionings).
pub(crate) fn in_cloud_frame<R: Rng>(
    set: &TrainingSet,
    object: usize,
    slot: usize,
    views: &[Vec<PreparedCloud>],
    grasp: &Grasp,
    rng: &mut R,
) -> Conditioned {
    let vi = rng.random_range(0..views[slot].len());
    let view = &views[slot][vi];
    let g_cam = grasp_in_camera(&set.objects[object].views[vi].camera_from_object, grasp);
    Conditioned {
        view: (slot, vi),
        cloud: view.points.clone(),
        grasp: view.centre_grasp(&g_cam),
        alpha: 0.0,
    }
}

pub(crate) use crate::refine::perturb;

/// Saved next to the weights after every epoch.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(crate) struct TrainState {
    pub epochs_done: usize,
    pub history: Vec<EpochRecord>,
    pub elapsed_s: f64,
}

/// Files and resume logic of one network's checkpoints.
pub(crate) struct Checkpoint<'a> {
    pub dir: &'a Path,
    pub weights: &'static str,
    pub config: &'static str,
    /// The data it was trained on (its own file: the two networks may use different data).
    pub recipe: &'static str,
    pub state: &'static str,
}

impl Checkpoint<'_> {
    /// If `resume` and a checkpoint exists: check its config equals `config`, load the
    /// weights into `varmap` and return the state. Otherwise a fresh state.
    pub fn start(
        &self,
        config: &serde_json::Value,
        varmap: &mut VarMap,
        resume: bool,
    ) -> Result<TrainState, ModelError> {
        std::fs::create_dir_all(self.dir).map_err(|e| ModelError::io(self.dir, e))?;
        let state_path = self.dir.join(self.state);
        if !(resume && state_path.is_file()) {
            return Ok(TrainState::default());
        }
        let cfg_path = self.dir.join(self.config);
        let saved: serde_json::Value = std::fs::read_to_string(&cfg_path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| {
                ModelError::BadConfig(format!(
                    "cannot resume: {} is missing or invalid",
                    cfg_path.display()
                ))
            })?;
        if saved.get("model") != config.get("model")
            || saved.get("training") != config.get("training")
        {
            return Err(ModelError::BadConfig(format!(
                "cannot resume: the configuration differs from the checkpoint's ({})",
                cfg_path.display()
            )));
        }
        weights::load_varmap(varmap, &self.dir.join(self.weights))?;
        let text =
            std::fs::read_to_string(&state_path).map_err(|e| ModelError::io(&state_path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| ModelError::BadConfig(format!("invalid {}: {e}", state_path.display())))
    }

    pub fn save(
        &self,
        varmap: &VarMap,
        config: &serde_json::Value,
        recipe: &serde_json::Value,
        state: &TrainState,
    ) -> Result<(), ModelError> {
        weights::save_varmap(varmap, &self.dir.join(self.weights))?;
        weights::write_json(&self.dir.join(self.config), config)?;
        weights::write_json(&self.dir.join(self.recipe), recipe)?;
        let s = serde_json::to_value(state).map_err(|e| ModelError::BadInput(e.to_string()))?;
        weights::write_json(&self.dir.join(self.state), &s)
    }
}

pub(crate) fn optimizer(varmap: &VarMap, cfg: &TrainConfig) -> Result<AdamW, ModelError> {
    Ok(AdamW::new(
        varmap.all_vars(),
        ParamsAdamW {
            lr: cfg.learning_rate,
            weight_decay: cfg.weight_decay,
            ..Default::default()
        },
    )?)
}

pub(crate) fn set_lr(opt: &mut AdamW, lr: f64) {
    opt.set_learning_rate(lr);
}

/// Object names of an index list (for the report).
pub(crate) fn names(set: &TrainingSet, idx: &[usize]) -> Vec<String> {
    idx.iter().map(|&i| set.objects[i].name.clone()).collect()
}

pub(crate) struct Clock(Instant);

impl Clock {
    pub fn start() -> Self {
        Self(Instant::now())
    }
    pub fn seconds(&self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}

pub(crate) fn cpu() -> Device {
    Device::Cpu
}
