//! capgrasp-models: everything that defines a grasp and how CAPGrasp produces one.
//!
//! - [`geometry`]: grasps, cones, the approach-space transform of the paper's Eq. 2-3,
//!   frames and control points (Eq. 4). Plain nalgebra types in `f64`.
//! - [`gripper`]: data-driven parallel-jaw gripper descriptions (Franka Panda default).
//! - [`task`]: progress and cancellation for long computations.
//! - [`feasibility`]: the cloud-based feasibility term f(g | cloud) that refinement and
//!   ranking multiply into the discriminator's score (an extension beyond the paper).

pub mod conditioning;
pub mod error;
pub mod feasibility;
pub mod geometry;
pub mod gripper;
pub mod init;
pub mod loss;
pub mod metrics;
pub mod nets;
pub mod refine;
pub mod sampler;
pub mod task;
pub mod train;
pub mod training_set;
pub mod weights;

pub use error::ModelError;
pub use feasibility::{CloudFeasibility, FeasibilityConfig};
pub use geometry::{
    ApproachSpace, Cone, GeometryError, Grasp, PANDA_CONTROL_POINTS, control_points,
    symmetric_control_points,
};
pub use gripper::Gripper;
pub use sampler::{RefineMode, SampleOutput, Sampler, ScoredGrasp};
pub use training_set::{TrainingObject, TrainingSet, TrainingSetSummary, View};
