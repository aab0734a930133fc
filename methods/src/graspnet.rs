//! `graspnet-filter` and `graspnet-filter-ur`: the paper's 6-DoF GraspNet baseline.
//!
//! An unconditioned CVAE (same backbone as CAPGrasp, no alpha, no approach space:
//! trained in the centred camera frame by `capgrasp train sampler` with
//! `"condition": "none"`) samples `n` grasps anywhere around the object; they are scored
//! with CAPGrasp's discriminator and only those whose approach lies in the cone are
//! returned. The reported kept ratio is the in-cone fraction BEFORE that filter (what
//! the paper's Table I measures). `-ur` runs unconstrained Metropolis-Hastings
//! refinement on all `n` grasps first, then filters; its kept ratio is measured after
//! refinement.
//!
//! Weights: `<weights>/graspnet/sampler.{safetensors,json}` plus the CAPGrasp
//! discriminator of `<weights>/`.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use capgrasp_models::Grasp;
use capgrasp_models::nets::cvae::Conditioning;
use capgrasp_models::sampler::{RefineMode, SampleOutput, Sampler};
use capgrasp_models::task::Task;

use crate::method::{Method, MethodError, ObjectInput, SampleRequest};

pub const NAME: &str = "graspnet-filter";
pub const NAME_UR: &str = "graspnet-filter-ur";
/// The sampler's folder inside a weights directory.
pub const WEIGHTS_SUBDIR: &str = "graspnet";

pub struct GraspNetFilter {
    sampler: Arc<Sampler>,
    refine: RefineMode,
}

impl GraspNetFilter {
    /// `refine` is `None` (`graspnet-filter`) or `Unconstrained` (`graspnet-filter-ur`).
    pub fn new(sampler: Arc<Sampler>, refine: RefineMode) -> Result<Self, MethodError> {
        if sampler.conditioning() != Conditioning::Unconditioned {
            return Err(MethodError::BadInput(format!(
                "graspnet-filter needs an unconditioned CVAE, these weights are conditioned on {}",
                sampler.conditioning().describe()
            )));
        }
        if !matches!(refine, RefineMode::None | RefineMode::Unconstrained) {
            return Err(MethodError::BadInput(
                "graspnet-filter refines without the cone or not at all".into(),
            ));
        }
        Ok(Self { sampler, refine })
    }
}

/// Both variants from `<weights_dir>/graspnet` and the discriminator of `weights_dir`,
/// or why they cannot be offered.
pub fn load(weights_dir: Option<&Path>) -> Result<Vec<Arc<dyn Method>>, String> {
    let dir = weights_dir.ok_or("no weights directory configured")?;
    let sampler = Sampler::load_split(&dir.join(WEIGHTS_SUBDIR), dir)
        .map_err(|e| format!("{e} (train it with `capgrasp train sampler --config models/weights/configs/graspnet.json --out {}`)", dir.join(WEIGHTS_SUBDIR).display()))?;
    let sampler = Arc::new(sampler);
    [RefineMode::None, RefineMode::Unconstrained]
        .into_iter()
        .map(|mode| {
            GraspNetFilter::new(sampler.clone(), mode)
                .map(|m| Arc::new(m) as Arc<dyn Method>)
                .map_err(|e| e.to_string())
        })
        .collect()
}

impl Method for GraspNetFilter {
    fn name(&self) -> &'static str {
        match self.refine {
            RefineMode::Unconstrained => NAME_UR,
            _ => NAME,
        }
    }

    fn weights(&self) -> Option<String> {
        Some(self.sampler.fingerprint.clone()).filter(|f| !f.is_empty())
    }

    fn summary(&self) -> &'static str {
        match self.refine {
            RefineMode::Unconstrained => {
                "6-DoF GraspNet-style unconstrained CVAE, unconstrained refinement, then filtered to the cone"
            }
            _ => "6-DoF GraspNet-style unconstrained CVAE, samples outside the cone discarded",
        }
    }

    fn sample(
        &self,
        object: &ObjectInput,
        request: &SampleRequest,
        task: &dyn Task,
    ) -> Result<SampleOutput, MethodError> {
        let start = Instant::now();
        request.validate(object)?;
        let cone = &request.cone;
        // Progress: decoding reports 0..0.5, scoring 0.5..1.
        let raw =
            self.sampler
                .sample_unconditioned(&object.cloud, request.n, request.seed, task)?;
        let (kept_ratio, mut grasps) = match self.refine {
            RefineMode::Unconstrained => {
                let out = self.sampler.score_in_cone(
                    &object.cloud,
                    cone,
                    &raw,
                    RefineMode::Unconstrained,
                    request.seed,
                    task,
                )?;
                (out.kept_ratio, out.grasps)
            }
            _ => {
                // Filtering before scoring gives the same grasps and scores, cheaper.
                let inside: Vec<Grasp> = raw
                    .iter()
                    .filter(|g| cone.contains(&g.approach()))
                    .copied()
                    .collect();
                let ratio = inside.len() as f64 / raw.len() as f64;
                if inside.is_empty() {
                    task.checkpoint(1.0, "no sample in the cone")?;
                    (ratio, Vec::new())
                } else {
                    let out = self.sampler.score_in_cone(
                        &object.cloud,
                        cone,
                        &inside,
                        RefineMode::None,
                        request.seed,
                        task,
                    )?;
                    (ratio, out.grasps)
                }
            }
        };
        grasps.retain(|g| g.in_cone);
        Ok(SampleOutput {
            grasps,
            kept_ratio,
            elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
        })
    }
}
