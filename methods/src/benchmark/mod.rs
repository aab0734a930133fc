//! The paper's simulation benchmark (section VI-A), resumable and deterministic.
//!
//! A run is a grid of units (object x method x alpha x sector). For each unit the
//! method samples grasps in the cone whose axis is the sector's centre, every grasp is
//! evaluated in the simulator, and its coverage of the object's successful ground-truth
//! grasps in that sector is recorded. Units are stored as JSON lines, one file per
//! object, so a run can be cancelled and resumed; [`aggregate`] turns stored units
//! into the paper's Table I (AUC / kept ratio per method and alpha), a per-object
//! table like its Table II, and success-over-coverage curves. See `docs/benchmark.md`.

pub mod aggregate;
pub mod config;
pub mod discriminator;
pub mod error;
pub mod object;
pub mod record;
pub mod runner;
pub mod suite;

pub use aggregate::{CurveSummary, MethodAlphaRow, ObjectMethodRow, Summary, aggregate};
pub use config::{
    BenchConfig, BenchRequest, DEFAULT_ALPHAS_DEG, DEFAULT_GRASPS_PER_SECTOR, unit_seed,
};
pub use discriminator::{DiscriminatorReport, discriminator_auc};
pub use error::BenchError;
pub use object::{
    BenchObject, CloudSource, FUSED_NOISE_M, FUSED_POINTS, ObjectPick, SURFACE_POINTS,
    load_held_out, load_held_out_where, pick_indices,
};
pub use record::{GraspOutcome, ResultsDir, UnitKey, UnitRecord};
pub use runner::{RunReport, run};
pub use suite::{SuiteConfig, SuiteGroup, SuiteReport, SuiteRow, run_suite};
