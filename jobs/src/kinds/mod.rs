//! The job kinds capgrasp runs. [`standard_registry`] holds the kinds that need nothing
//! but the database; [`product_registry`] adds those that read objects' files.

mod evaluate;
mod inputs;
mod sample;
mod testing;

pub use evaluate::{Evaluate, EvaluatePayload};
pub use sample::{ConeSpec, SAMPLE_METHODS, Sample, SamplePayload};
pub use testing::{Noop, NoopPayload, Sleep, SleepPayload};

use capgrasp_store::BlobStore;

use crate::kind::Registry;

/// `noop` and `sleep` (health checks, tests, the overhead benchmark).
pub fn standard_registry() -> Registry {
    Registry::new().with(Noop).with(Sleep)
}

/// Every kind this build can run, reading objects' original files from `blobs`: what
/// `capgrasp serve` and `capgrasp worker` register.
pub fn product_registry(blobs: BlobStore) -> Registry {
    standard_registry()
        .with(Evaluate::new(blobs.clone()))
        .with(Sample::new(blobs))
}
