//! The job kinds capgrasp runs. [`standard_registry`] holds the kinds that need nothing
//! but the database; [`product_registry`] adds those that read objects' files.

mod benchmark;
mod dataset;
mod evaluate;
mod inputs;
mod refine;
mod sample;
mod testing;
mod train;

pub(crate) use inputs::check_reference;

pub use benchmark::{Benchmark, BenchmarkPayload};
pub use dataset::{GenerateDataset, GenerateDatasetPayload};
pub use evaluate::{Evaluate, EvaluatePayload};
pub use refine::{Refine, RefineMode, RefinePayload};
pub use sample::{ConeSpec, Sample, SamplePayload};
pub use testing::{Noop, NoopPayload, Sleep, SleepPayload};
pub use train::{Network, Train, TrainPayload};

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
    // Datasets and trained weights live beside the blobs: `<data_dir>/{datasets,weights}`.
    let data_dir = blobs.root().parent().unwrap_or(blobs.root()).to_path_buf();
    standard_registry()
        .with(GenerateDataset::new(&data_dir))
        .with(Train::new(&data_dir))
        .with(Refine::new(
            blobs.clone(),
            weights_dir.map(Path::to_path_buf),
        ))
        .with(Benchmark::for_blobs(&blobs, methods.clone()))
        .with(Evaluate::new(blobs.clone()))
        .with(Sample::new(blobs, methods))
}
