//! capgrasp-sim: simulated grasp evaluation.
//!
//! Two stages judge a parallel-jaw grasp on an object mesh:
//! - [`analytic`] (parry3d): open-gripper collision, closing to first contact with ray
//!   grids over the pads, the antipodal friction-cone test and a robust quality;
//! - [`physics`] (rapier3d): one small world per grasp, force-driven fingers, then the
//!   paper's protocol (gravity on, linear then angular acceleration of the hand).
//!
//! [`evaluate`] runs them over many grasps in parallel (rayon, independent worlds) and
//! reports progress and honours cancellation through [`capgrasp_models::task::Task`].
//! [`acronym`] reads ACRONYM grasp files and [`agreement`] compares outcomes with labels.

pub mod acronym;
pub mod agreement;
pub mod analytic;
pub mod config;
mod convert;
pub mod error;
pub mod evaluate;
pub mod grasp_file;
mod hand_mesh;
pub mod mesh;
mod obb;
pub mod physics;

pub use agreement::{Agreement, Confusion};
pub use config::{ClosingMode, EvalConfig, GravityMode, Stage};
pub use error::SimError;
pub use evaluate::{Outcome, Verdict, evaluate};
pub use mesh::{Environment, ObjectMesh};
