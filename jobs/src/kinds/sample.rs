//! `sample`: grasps for an object inside an approach cone, by any method of
//! `capgrasp_methods` (the GPD-style antipodal sampler with in-cone hand search; the
//! CAPGrasp variants when their weights load), stored as a new grasp set in the job's
//! completion transaction. A method that is unknown or unavailable (no weights) is a
//! 422 at enqueue, not a failed job.

use std::sync::Arc;

use nalgebra::Vector3;
use serde::Deserialize;
use serde_json::{Value, json};

use capgrasp_methods::method::{
    DEFAULT_CLOUD_POINTS, MAX_GRASPS, MethodError, ObjectInput, SampleRequest,
};
use capgrasp_methods::registry::Registry as Methods;
use capgrasp_models::Cone;
use capgrasp_models::task::Task;
use capgrasp_store::BlobStore;
use capgrasp_store::constraints::Frame;
use capgrasp_store::grasp_sets::{NewGrasp, NewGraspSet, insert_grasp_set};

use super::inputs::{constraint_in, object_in, read_object};
use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind, Reference};

pub struct Sample {
    blobs: BlobStore,
    methods: Arc<Methods>,
}

impl Sample {
    pub fn new(blobs: BlobStore, methods: Arc<Methods>) -> Self {
        Self { blobs, methods }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConeSpec {
    /// Approach axis in the object's frame (normalised here).
    pub axis: [f64; 3],
    pub half_angle_deg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SamplePayload {
    pub object_id: i64,
    /// The cone, inline...
    #[serde(default)]
    pub constraint: Option<ConeSpec>,
    /// ...or a stored constraint (the grasp set then refers to it).
    #[serde(default)]
    pub constraint_id: Option<i64>,
    /// A `capgrasp_methods` method name (`antipodal`, `capgrasp-cr`, ...).
    pub method: String,
    pub n: usize,
    #[serde(default)]
    pub seed: u64,
    /// Name of the grasp set (default: "<method> x<n>").
    #[serde(default)]
    pub name: Option<String>,
}

pub struct Sampled {
    project_id: i64,
    object_id: i64,
    constraint_id: Option<i64>,
    cone: Cone,
    method: String,
    name: String,
    params: Value,
    grasps: Vec<NewGrasp>,
}

fn method_failure(e: MethodError) -> JobFailure {
    match e {
        MethodError::Cancelled(_) => JobFailure::Cancelled,
        other => JobFailure::permanent(other),
    }
}

impl JobKind for Sample {
    type Payload = SamplePayload;
    type Output = Sampled;

    fn name(&self) -> &'static str {
        "sample"
    }

    fn validate(&self, p: &SamplePayload, _project: Option<&str>) -> Result<(), String> {
        self.methods.get(&p.method).map_err(|e| e.to_string())?;
        if !(1..=MAX_GRASPS).contains(&p.n) {
            return Err(format!("n must be between 1 and {MAX_GRASPS}, got {}", p.n));
        }
        if p.object_id <= 0 {
            return Err(format!(
                "object_id must be an object id, got {}",
                p.object_id
            ));
        }
        match (&p.constraint, p.constraint_id) {
            (Some(_), Some(_)) => {
                Err("give either `constraint` or `constraint_id`, not both".into())
            }
            (None, None) => Err(
                "a cone is required: `constraint` {axis, half_angle_deg} or `constraint_id`".into(),
            ),
            (Some(c), None) => Cone::from_degrees(Vector3::from(c.axis), c.half_angle_deg)
                .map(|_| ())
                .map_err(|e| format!("constraint: {e}")),
            (None, Some(_)) => Ok(()),
        }
    }

    fn references(&self, p: &SamplePayload) -> Vec<Reference> {
        let mut refs = vec![Reference::Object(p.object_id)];
        refs.extend(p.constraint_id.map(Reference::Constraint));
        refs
    }

    fn run(&self, p: SamplePayload, ctx: &JobContext) -> Result<Sampled, JobFailure> {
        ctx.checkpoint(0.0, "loading the object")?;
        let method = self.methods.get(&p.method).map_err(method_failure)?;
        let (object_id, constraint_id) = (p.object_id, p.constraint_id);
        let project = ctx.project_id().map(str::to_owned);
        let (object, stored) = ctx.read(|db| async move {
            let project = project.as_deref();
            let object = object_in(&db, project, object_id).await?;
            let stored = match constraint_id {
                Some(id) => Some(constraint_in(&db, project, id).await?),
                None => None,
            };
            Ok::<_, capgrasp_store::StoreError>((object, stored))
        })?;
        let cone = match (&p.constraint, &stored) {
            (Some(c), _) => Cone::from_degrees(Vector3::from(c.axis), c.half_angle_deg)
                .map_err(|e| JobFailure::permanent(format!("constraint: {e}")))?,
            (None, Some(c)) => {
                if c.frame != Frame::Object {
                    return Err(JobFailure::permanent(format!(
                        "constraint {} is in the {:?} frame; sampling needs an object-frame cone",
                        c.id, c.frame
                    )));
                }
                if c.project_id != object.project_id {
                    return Err(JobFailure::permanent(format!(
                        "constraint {} belongs to another project than object {}",
                        c.id, object.id
                    )));
                }
                c.cone().map_err(JobFailure::from)?
            }
            (None, None) => return Err(JobFailure::permanent("the payload names no cone")),
        };

        let scan = read_object(&self.blobs, &object)?;
        ctx.checkpoint(0.05, "preparing the object")?;
        let input = ObjectInput::from_scan(&scan, DEFAULT_CLOUD_POINTS, p.seed);
        let request = SampleRequest {
            cone,
            n: p.n,
            seed: p.seed,
        };
        request.validate(&input).map_err(method_failure)?;
        let output = method
            .sample(&input, &request, ctx)
            .map_err(method_failure)?;
        let grasps = output
            .grasps
            .iter()
            .map(|g| NewGrasp {
                score: Some(f64::from(g.score)),
                in_cone: Some(g.in_cone),
                cone_angle_deg: Some(g.cone_angle_deg),
                ..NewGrasp::from_pose(&g.grasp)
            })
            .collect();
        Ok(Sampled {
            project_id: object.project_id,
            object_id: object.id,
            constraint_id: p.constraint_id,
            cone,
            method: p.method.clone(),
            name: p
                .name
                .clone()
                .unwrap_or_else(|| format!("{} x{}", p.method, p.n)),
            params: json!({
                "method": p.method,
                "n": p.n,
                "seed": p.seed,
                "cone": { "axis": [cone.axis().x, cone.axis().y, cone.axis().z], "half_angle_deg": cone.half_angle_deg() },
                "kept_ratio": output.kept_ratio,
                "elapsed_ms": output.elapsed_ms,
                "weights": method.weights(),
            }),
            grasps,
        })
    }

    async fn commit(&self, out: Sampled, cx: &mut CommitContext<'_>) -> Result<Value, JobFailure> {
        let new = NewGraspSet {
            project_id: out.project_id,
            object_id: out.object_id,
            constraint_id: out.constraint_id,
            cone: Some(out.cone),
            name: out.name,
            method: out.method,
            params: out.params,
            job_id: Some(cx.job_id.to_string()),
            partial: cx.partial,
            created_by: cx.created_by.and_then(|u| u.parse().ok()),
        };
        let set = insert_grasp_set(cx.conn, &new, &out.grasps).await?;
        Ok(json!({ "grasp_set_id": set.id, "grasps": out.grasps.len() }))
    }
}
