//! `gonet-discrete`: the paper's GoNet baseline, a discrete approach-constrained sampler.
//!
//! The sphere of approach directions is cut into yaw x pitch bins in the cloud's frame
//! (`capgrasp_models::conditioning::ApproachBins`: azimuth about +y, elevation from the
//! x-z plane; the resolution is part of the weights' config). The CVAE is conditioned on
//! the one-hot bin of the grasp's approach (trained by `capgrasp train sampler` with
//! `"condition": {"bins": {"yaw": Y, "pitch": P}}`). A cone is served by the bins whose
//! region intersects it (exact test), the `n` grasps shared among them in proportion to
//! how much of the cone each covers; every grasp is scored with CAPGrasp's
//! discriminator in the cone's approach space.
//!
//! Decision: the grasps are NOT filtered to the cone. GoNet constrains by its bins, and
//! the paper reports GoNet kept ratios below 100% (99% real-world, 64.64% with
//! unconstrained refinement in simulation), so its samples are returned as generated;
//! the kept ratio is the fraction whose approach lies in the cone. A bin reaches past
//! the cone, so coarse bins and narrow cones give lower kept ratios: that is the
//! discreteness the paper measures.
//!
//! Weights: `<weights>/gonet/sampler.{safetensors,json}` plus the CAPGrasp
//! discriminator of `<weights>/`.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use capgrasp_models::conditioning::ApproachBins;
use capgrasp_models::nets::cvae::Conditioning;
use capgrasp_models::sampler::{RefineMode, SampleOutput, Sampler};
use capgrasp_models::task::Task;

use crate::method::{Method, MethodError, ObjectInput, SampleRequest};

pub const NAME: &str = "gonet-discrete";
/// The sampler's folder inside a weights directory.
pub const WEIGHTS_SUBDIR: &str = "gonet";

pub struct GoNetDiscrete {
    sampler: Arc<Sampler>,
    bins: ApproachBins,
}

impl GoNetDiscrete {
    pub fn new(sampler: Arc<Sampler>) -> Result<Self, MethodError> {
        match sampler.conditioning() {
            Conditioning::Bins(bins) => Ok(Self { sampler, bins }),
            other => Err(MethodError::BadInput(format!(
                "gonet-discrete needs a CVAE conditioned on approach bins, these weights are conditioned on {}",
                other.describe()
            ))),
        }
    }

    /// The bin layout of the loaded weights.
    pub fn bins(&self) -> ApproachBins {
        self.bins
    }
}

/// The method from `<weights_dir>/gonet` and the discriminator of `weights_dir`, or why
/// it cannot be offered.
pub fn load(weights_dir: Option<&Path>) -> Result<Vec<Arc<dyn Method>>, String> {
    let dir = weights_dir.ok_or("no weights directory configured")?;
    let sampler = Sampler::load_split(&dir.join(WEIGHTS_SUBDIR), dir)
        .map_err(|e| format!("{e} (train it with `capgrasp train sampler --config models/weights/configs/gonet.json --out {}`)", dir.join(WEIGHTS_SUBDIR).display()))?;
    let method = GoNetDiscrete::new(Arc::new(sampler)).map_err(|e| e.to_string())?;
    Ok(vec![Arc::new(method)])
}

impl Method for GoNetDiscrete {
    fn name(&self) -> &'static str {
        NAME
    }

    fn weights(&self) -> Option<String> {
        Some(self.sampler.fingerprint.clone()).filter(|f| !f.is_empty())
    }

    fn summary(&self) -> &'static str {
        "GoNet-style CVAE conditioned on discrete yaw/pitch approach bins; a cone is served by the bins it overlaps"
    }

    fn sample(
        &self,
        object: &ObjectInput,
        request: &SampleRequest,
        task: &dyn Task,
    ) -> Result<SampleOutput, MethodError> {
        let start = Instant::now();
        request.validate(object)?;
        let share: Vec<(usize, usize)> = self
            .bins
            .split(&request.cone, request.n)
            .into_iter()
            .filter(|&(_, k)| k > 0)
            .collect();
        let grasps = self
            .sampler
            .sample_in_bins(&object.cloud, &share, request.seed, task)?;
        let mut out = self.sampler.score_in_cone(
            &object.cloud,
            &request.cone,
            &grasps,
            RefineMode::None,
            request.seed,
            task,
        )?;
        out.elapsed_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(out)
    }
}
