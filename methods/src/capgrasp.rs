//! CAPGrasp with no (`-nr`), unconstrained (`-ur`) and constrained (`-cr`) refinement.
//!
//! The sampler these methods share comes from `Sampler::load`, so it carries the
//! weights folder's feasibility config: by default the cloud-based feasibility term is
//! on (Metropolis-Hastings targets D x f inside the cone, grasps are ranked by D x f; an
//! extension beyond the paper, docs/models.md); a `feasibility.json` with
//! `{"enabled": false}` in the folder gives the paper's sampler.

use std::sync::Arc;

use capgrasp_models::sampler::{RefineMode, SampleOutput, Sampler};
use capgrasp_models::task::Task;

use crate::method::{Method, MethodError, ObjectInput, SampleRequest};

pub struct CapGrasp {
    sampler: Arc<Sampler>,
    refine: RefineMode,
}

impl CapGrasp {
    pub fn new(sampler: Arc<Sampler>, refine: RefineMode) -> Self {
        Self { sampler, refine }
    }
}

/// The registered name of the CAPGrasp variant with this refinement.
pub fn variant_name(refine: RefineMode) -> &'static str {
    match refine {
        RefineMode::None => "capgrasp-nr",
        RefineMode::Unconstrained => "capgrasp-ur",
        RefineMode::Constrained => "capgrasp-cr",
        RefineMode::Gradient => "capgrasp-gr",
    }
}

impl Method for CapGrasp {
    fn name(&self) -> &'static str {
        variant_name(self.refine)
    }

    fn weights(&self) -> Option<String> {
        Some(self.sampler.fingerprint.clone()).filter(|f| !f.is_empty())
    }

    fn summary(&self) -> &'static str {
        match self.refine {
            RefineMode::None => "CAPGrasp CVAE in the approach space, no refinement",
            RefineMode::Unconstrained => {
                "CAPGrasp with unconstrained Metropolis-Hastings refinement"
            }
            RefineMode::Constrained => {
                "CAPGrasp with constrained Metropolis-Hastings refinement (the paper's)"
            }
            RefineMode::Gradient => {
                "CAPGrasp with discriminator-gradient refinement projected into the cone"
            }
        }
    }

    fn sample(
        &self,
        object: &ObjectInput,
        request: &SampleRequest,
        task: &dyn Task,
    ) -> Result<SampleOutput, MethodError> {
        request.validate(object)?;
        Ok(self.sampler.sample(
            &object.cloud,
            &request.cone,
            request.n,
            self.refine,
            request.seed,
            task,
        )?)
    }
}
