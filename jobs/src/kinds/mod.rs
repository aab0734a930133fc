//! The job kinds capgrasp runs. [`standard_registry`] is what the server and the
//! `capgrasp worker` process register.

mod testing;

pub use testing::{Noop, NoopPayload, Sleep, SleepPayload};

use crate::kind::Registry;

/// Every kind this build can run.
pub fn standard_registry() -> Registry {
    Registry::new().with(Noop).with(Sleep)
}
