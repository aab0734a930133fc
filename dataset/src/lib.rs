//! capgrasp-dataset: objects, simulated views and labelled grasps for training and benchmarks.
//!
//! - [`procedural`] and [`objects`]: seeded procedural shapes and mesh files;
//! - [`families`]: shape families for training sets and generalisation suites
//!   ([`implicit`] meshes the implicit ones);
//! - [`camera`]: the simulated depth camera (partial clouds in the y-up camera frame);
//! - [`antipodal`]: candidate grasps (also a geometric sampler for clouds with normals);
//! - [`generate`]: labels from capgrasp-sim, views, one `.npz` per object, resumable;
//! - [`format`] and [`npz`]: the documented folder layout and its reader;
//! - [`acronym`]: importing ACRONYM grasp files into the same layout.

pub mod acronym;
pub mod antipodal;
pub mod camera;
pub mod error;
pub mod families;
pub mod format;
pub mod generate;
pub mod implicit;
pub mod mesh;
pub mod npz;
pub mod objects;
pub mod procedural;
pub mod recipe;
pub mod seeds;
pub mod stats;
pub mod training;

pub use antipodal::{AntipodalGrasp, CloudSurface, Surface, antipodal_grasps};
pub use error::DatasetError;
pub use families::Family;
pub use format::{Dataset, LabelledGrasp, Manifest, ObjectData, ObjectEntry, Split};
pub use generate::{GenerateReport, generate};
pub use mesh::{Hit, Mesh, MeshError, ObjectMesh};
pub use recipe::{ObjectSource, Recipe};
