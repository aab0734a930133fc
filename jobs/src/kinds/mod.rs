//! The job kinds capgrasp runs. [`standard_registry`] holds the kinds that need nothing
//! but the database; [`product_registry`] adds those that read objects' files.

mod benchmark;
mod evaluate;
mod inputs;
mod sample;
mod testing;

pub use benchmark::{Benchmark, BenchmarkPayload};
pub use evaluate::{Evaluate, EvaluatePayload};
pub use sample::{ConeSpec, Sample, SamplePayload};
pub use testing::{Noop, NoopPayload, Sleep, SleepPayload};

use std::path::Path;
use std::sync::Arc;

use capgrasp_methods::registry::Registry as Methods;
use capgrasp_store::BlobStore;

use crate::kind::Registry;

/// `noop` and `sleep` (health checks, tests, the overhead benchmark).
pub fn standard_registry() -> Registry {
    Registry::new().with(Noop).with(Sleep)
}

/// Every kind this build can run, reading objects' original files from `blobs`: what
/// `capgrasp serve` and `capgrasp worker` register. CAPGrasp weights come from
/// `capgrasp_models::weights::default_weights_dir()` (`CAPGRASP_WEIGHTS`); without them
/// only the geometric methods are offered.
pub fn product_registry(blobs: BlobStore) -> Registry {
    let weights = capgrasp_models::weights::default_weights_dir();
    product_registry_with(blobs, Some(&weights))
}

/// [`product_registry`] with CAPGrasp weights from `weights_dir` (`None`: geometric
/// methods only).
pub fn product_registry_with(blobs: BlobStore, weights_dir: Option<&Path>) -> Registry {
    let methods = Arc::new(Methods::standard(weights_dir));
    standard_registry()
        .with(Benchmark::for_blobs(&blobs, methods.clone()))
        .with(Evaluate::new(blobs.clone()))
        .with(Sample::new(blobs, methods))
}
