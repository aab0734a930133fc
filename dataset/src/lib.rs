//! capgrasp-dataset: objects, simulated views and labelled grasps for training and benchmarks.

pub mod antipodal;
pub mod camera;
pub mod mesh;
pub mod procedural;
pub mod seeds;

pub use mesh::{Hit, Mesh, MeshError, ObjectMesh};
