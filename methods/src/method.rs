//! The `Method` trait every selectable grasp sampler implements, and its input/output.
//!
//! Adding a method is one `impl Method` and one line in [`crate::registry::Registry::standard`].

use capgrasp_models::Cone;
use capgrasp_models::sampler::SampleOutput;
use capgrasp_models::task::{Cancelled, Task};
use nalgebra::{Point3, Vector3};

/// The object a method samples on, in the scan's frame, metres.
#[derive(Clone, Debug, Default)]
pub struct ObjectInput {
    pub cloud: Vec<Point3<f32>>,
    /// Outward normals, one per cloud point, when known (meshes, scans with normals).
    pub normals: Option<Vec<Vector3<f32>>>,
    /// The triangle mesh, when the object is one: geometric methods sample its surface
    /// and check collisions against it.
    pub mesh: Option<TriangleMesh>,
}

#[derive(Clone, Debug, Default)]
pub struct TriangleMesh {
    pub vertices: Vec<Point3<f32>>,
    pub triangles: Vec<[u32; 3]>,
}

/// Points of the cloud a method sees when the object is a mesh.
pub const DEFAULT_CLOUD_POINTS: usize = 1024;

impl ObjectInput {
    /// The input for a scan: a cloud of `cloud_points` points (surface samples of a
    /// mesh, FPS of a cloud) with normals where known, and the mesh itself.
    pub fn from_scan(scan: &capgrasp_scan::Scan, cloud_points: usize, seed: u64) -> Self {
        let cloud = scan.to_cloud(cloud_points, seed);
        Self {
            cloud: cloud.points,
            normals: cloud.normals,
            mesh: scan.is_mesh().then(|| TriangleMesh {
                vertices: scan.points.clone(),
                triangles: scan.triangles.clone(),
            }),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleRequest {
    pub cone: Cone,
    pub n: usize,
    pub seed: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum MethodError {
    #[error("unknown method {name:?}; available: {available}")]
    Unknown { name: String, available: String },
    #[error("method {name} is not available: {reason}")]
    Unavailable { name: String, reason: String },
    #[error("invalid input: {0}")]
    BadInput(String),
    #[error(transparent)]
    Model(#[from] capgrasp_models::error::ModelError),
    #[error("cancelled")]
    Cancelled(#[from] Cancelled),
}

/// Most grasps one request may ask for (the same bound as the CAPGrasp sampler's).
pub const MAX_GRASPS: usize = capgrasp_models::sampler::MAX_GRASPS;

impl SampleRequest {
    pub fn validate(&self, object: &ObjectInput) -> Result<(), MethodError> {
        if self.n == 0 || self.n > MAX_GRASPS {
            return Err(MethodError::BadInput(format!(
                "the number of grasps must be in 1..={MAX_GRASPS}, got {}",
                self.n
            )));
        }
        if object.cloud.len() < 16 {
            return Err(MethodError::BadInput(format!(
                "the object needs at least 16 points, it has {}",
                object.cloud.len()
            )));
        }
        if let Some(n) = &object.normals
            && n.len() != object.cloud.len()
        {
            return Err(MethodError::BadInput(format!(
                "{} points but {} normals",
                object.cloud.len(),
                n.len()
            )));
        }
        Ok(())
    }
}

pub trait Method: Send + Sync {
    /// Stable name used by the CLI, the API and stored results.
    fn name(&self) -> &'static str;
    /// One line for people choosing a method.
    fn summary(&self) -> &'static str;
    /// Which weights a learned method runs ([`Sampler::fingerprint`]), recorded with its
    /// results; `None` for methods without weights.
    ///
    /// [`Sampler::fingerprint`]: capgrasp_models::sampler::Sampler::fingerprint
    fn weights(&self) -> Option<String> {
        None
    }
    /// Grasps sorted by score (best first), in the object's frame.
    fn sample(
        &self,
        object: &ObjectInput,
        request: &SampleRequest,
        task: &dyn Task,
    ) -> Result<SampleOutput, MethodError>;
}
