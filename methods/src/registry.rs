//! Methods by name.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use capgrasp_models::sampler::{RefineMode, Sampler};

use crate::antipodal::Antipodal;
use crate::capgrasp::CapGrasp;
use crate::method::{Method, MethodError};
use crate::{gonet, graspnet};

#[derive(Clone, Default)]
pub struct Registry {
    methods: BTreeMap<&'static str, Arc<dyn Method>>,
    /// Why methods that need weights are missing, for a clear error.
    unavailable: BTreeMap<&'static str, String>,
}

/// The CAPGrasp variants, registered together from one set of weights.
const CAPGRASP_VARIANTS: [RefineMode; 4] = [
    RefineMode::None,
    RefineMode::Unconstrained,
    RefineMode::Constrained,
    RefineMode::Gradient,
];

impl Registry {
    /// Every method of the project. CAPGrasp variants load their weights from
    /// `weights_dir`; when that fails they are listed as unavailable with the reason.
    pub fn standard(weights_dir: Option<&Path>) -> Self {
        let mut r = Self::default();
        r.register(Arc::new(Antipodal::default()));
        match weights_dir.map(Sampler::load) {
            Some(Ok(sampler)) => {
                let sampler = Arc::new(sampler);
                for mode in CAPGRASP_VARIANTS {
                    r.register(Arc::new(CapGrasp::new(sampler.clone(), mode)));
                }
            }
            Some(Err(e)) => r.mark_capgrasp_unavailable(e.to_string()),
            None => r.mark_capgrasp_unavailable("no weights directory configured".into()),
        }
        // Learned baselines: their samplers in sub-folders, CAPGrasp's discriminator.
        r.register_loaded(
            &[graspnet::NAME, graspnet::NAME_UR],
            graspnet::load(weights_dir),
        );
        r.register_loaded(&[gonet::NAME], gonet::load(weights_dir));
        r
    }

    /// Register the methods a loader built, or list `names` as unavailable with its reason.
    pub fn register_loaded(
        &mut self,
        names: &[&'static str],
        loaded: Result<Vec<Arc<dyn Method>>, String>,
    ) {
        match loaded {
            Ok(methods) => methods.into_iter().for_each(|m| self.register(m)),
            Err(reason) => {
                for name in names {
                    self.unavailable.insert(name, reason.clone());
                }
            }
        }
    }

    fn mark_capgrasp_unavailable(&mut self, reason: String) {
        for mode in CAPGRASP_VARIANTS {
            self.unavailable
                .insert(crate::capgrasp::variant_name(mode), reason.clone());
        }
    }

    pub fn register(&mut self, method: Arc<dyn Method>) {
        self.unavailable.remove(method.name());
        self.methods.insert(method.name(), method);
    }

    pub fn get(&self, name: &str) -> Result<Arc<dyn Method>, MethodError> {
        if let Some(m) = self.methods.get(name) {
            return Ok(m.clone());
        }
        if let Some(reason) = self.unavailable.get(name) {
            return Err(MethodError::Unavailable {
                name: name.to_string(),
                reason: reason.clone(),
            });
        }
        Err(MethodError::Unknown {
            name: name.to_string(),
            available: self.names().join(", "),
        })
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.methods.keys().copied().collect()
    }

    pub fn iter(&self) -> impl Iterator<Item = &Arc<dyn Method>> {
        self.methods.values()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_and_unavailable_methods_explain_themselves() {
        let r = Registry::standard(None);
        assert!(r.get("antipodal").is_ok());
        let e = r.get("nope").err().unwrap().to_string();
        assert!(e.contains("antipodal"), "{e}");
        let e = r.get("capgrasp-cr").err().unwrap().to_string();
        assert!(e.contains("no weights"), "{e}");
        for name in ["graspnet-filter", "graspnet-filter-ur", "gonet-discrete"] {
            let e = r.get(name).err().unwrap().to_string();
            assert!(e.contains("not available"), "{e}");
        }
    }

    #[test]
    fn every_capgrasp_variant_is_registered_with_the_shipped_weights() {
        let weights = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/weights");
        let r = Registry::standard(Some(&weights));
        for mode in [
            RefineMode::None,
            RefineMode::Unconstrained,
            RefineMode::Constrained,
            RefineMode::Gradient,
        ] {
            let name = crate::capgrasp::variant_name(mode);
            assert!(r.get(name).is_ok(), "{name} is not registered");
        }
        // Without weights every variant says why it is missing.
        let none = Registry::standard(None);
        let e = none.get("capgrasp-gr").err().unwrap().to_string();
        assert!(e.contains("no weights"), "{e}");
    }
}
