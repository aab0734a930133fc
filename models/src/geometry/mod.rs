//! Grasp geometry on nalgebra.
//!
//! Conventions (see ARCHITECTURE.md for the drawing):
//! - A grasp is a unit quaternion (scalar first, `[w, x, y, z]`) and a position in metres.
//! - Gripper frame: origin at the hand base, fingers open along +x, the approach
//!   vector is +z (the third column of the rotation matrix).
//! - Geometry is `f64`; point clouds are `f32` and are transformed in `f64` internally.

mod approach_space;
mod cone;
mod control_points;
mod error;
pub mod frames;
mod grasp;

pub use approach_space::ApproachSpace;
pub use cone::Cone;
pub use control_points::{PANDA_CONTROL_POINTS, control_points, symmetric_control_points};
pub use error::GeometryError;
pub use grasp::Grasp;
