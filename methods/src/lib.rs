//! capgrasp-methods: the grasp samplers a user can pick by name, and the simulation
//! benchmark of the paper's section VI-A (sectors, coverage, success-over-coverage AUC,
//! kept ratio).

pub mod antipodal;
pub mod benchmark;
pub mod capgrasp;
pub mod coverage;
pub mod curve;
pub mod gonet;
pub mod graspnet;
pub mod method;
pub mod registry;
pub mod sectors;
pub mod spread;

pub use coverage::{CoverageRule, kept_ratio};
pub use curve::{CurvePoint, SuccessCoverageCurve};
pub use method::{Method, MethodError, ObjectInput, SampleRequest, TriangleMesh};
pub use registry::Registry;
pub use sectors::{SECTOR_COUNT, Sector, sector_of, sectors};
