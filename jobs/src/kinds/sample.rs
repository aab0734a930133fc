//! `sample`: grasps for an object inside an approach cone, stored as a new grasp set.
//!
//! Method `antipodal` (geometric, GPD style): antipodal contact pairs from
//! `capgrasp_dataset::antipodal`; for each pair the hand is rolled about its closing
//! axis so that its approach comes as close to the cone axis as the pair allows (the
//! in-cone hand search); pairs that cannot reach the cone are dropped; on meshes the
//! simulator's analytic stage removes colliding hands and scores the rest by its robust
//! friction margin. The learned CAPGrasp methods are not offered by this build (no
//! trained weights are shipped), so enqueueing them is a 422, not a failed job.

use nalgebra::{Point3, Vector3};
use serde::Deserialize;
use serde_json::{Value, json};

use capgrasp_dataset::antipodal::{CloudSurface, Surface, antipodal_grasps, grasp_from_axis};
use capgrasp_dataset::{Mesh, ObjectMesh as SurfaceMesh};
use capgrasp_models::task::{Cancelled, Task};
use capgrasp_models::{Cone, Grasp, Gripper};
use capgrasp_sim::{EvalConfig, Stage};
use capgrasp_store::constraints::{self, Frame};
use capgrasp_store::grasp_sets::{NewGrasp, NewGraspSet, insert_grasp_set};
use capgrasp_store::{BlobStore, objects};

use super::inputs::read_object;
use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind};

/// Most grasps one job may ask for.
pub const MAX_SAMPLES: usize = 5000;
/// Methods this kind implements.
pub const SAMPLE_METHODS: [&str; 1] = ["antipodal"];
/// Antipodal pairs drawn per requested grasp: the cone and the collision test drop many.
const OVERSAMPLE: usize = 4;
/// Surface points for objects sampled as clouds.
const CLOUD_POINTS: usize = 4096;

pub struct Sample {
    blobs: BlobStore,
    gripper: Gripper,
}

impl Sample {
    pub fn new(blobs: BlobStore) -> Self {
        Self {
            blobs,
            gripper: Gripper::franka_panda(),
        }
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
    name: String,
    params: Value,
    grasps: Vec<NewGrasp>,
    candidates: usize,
}

impl JobKind for Sample {
    type Payload = SamplePayload;
    type Output = Sampled;

    fn name(&self) -> &'static str {
        "sample"
    }

    fn validate(&self, p: &SamplePayload) -> Result<(), String> {
        if !SAMPLE_METHODS.contains(&p.method.as_str()) {
            return Err(format!(
                "method '{}' is not available in this build (available: {}); the learned CAPGrasp \
                 methods need trained weights",
                p.method,
                SAMPLE_METHODS.join(", ")
            ));
        }
        if !(1..=MAX_SAMPLES).contains(&p.n) {
            return Err(format!(
                "n must be between 1 and {MAX_SAMPLES}, got {}",
                p.n
            ));
        }
        if p.object_id <= 0 {
            return Err(format!(
                "object_id must be an object id, got {}",
                p.object_id
            ));
        }
        match (&p.constraint, p.constraint_id) {
            (Some(_), Some(_)) => {
                return Err("give either `constraint` or `constraint_id`, not both".into());
            }
            (None, None) => {
                return Err(
                    "a cone is required: `constraint` {axis, half_angle_deg} or `constraint_id`"
                        .into(),
                );
            }
            (Some(c), None) => {
                Cone::from_degrees(Vector3::from(c.axis), c.half_angle_deg)
                    .map_err(|e| format!("constraint: {e}"))?;
            }
            (None, Some(_)) => {}
        }
        Ok(())
    }

    fn run(&self, p: SamplePayload, ctx: &JobContext) -> Result<Sampled, JobFailure> {
        ctx.checkpoint(0.0, "loading the object")?;
        let (object_id, constraint_id) = (p.object_id, p.constraint_id);
        let (object, stored) = ctx.read(|db| async move {
            let object = objects::get_object(&db, object_id).await?;
            let stored = match constraint_id {
                Some(id) => Some(constraints::get(&db, id).await?),
                None => None,
            };
            Ok::<_, capgrasp_store::StoreError>((object, stored))
        })?;
        let cone = match (&p.constraint, &stored) {
            (Some(c), _) => Cone::from_degrees(Vector3::from(c.axis), c.half_angle_deg),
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
                Cone::from_degrees(Vector3::from(c.axis), c.half_angle_deg)
            }
            (None, None) => unreachable_cone(),
        }
        .map_err(|e| JobFailure::permanent(format!("constraint: {e}")))?;

        let scan = read_object(&self.blobs, &object)?;
        ctx.checkpoint(0.05, "preparing the surface")?;
        let surface = surface_of(&scan, p.seed)?;
        ctx.checkpoint(0.1, "sampling antipodal pairs")?;
        let pairs = antipodal_grasps(
            surface.as_ref(),
            &self.gripper,
            (p.n * OVERSAMPLE).max(64),
            p.seed,
        );
        ctx.checkpoint(0.3, "searching hand orientations in the cone")?;
        let mut in_cone: Vec<Grasp> = pairs
            .iter()
            .filter_map(|pair| rolled_into_cone(&pair.grasp, &pair.contacts, &cone))
            .collect();

        // Meshes: drop colliding hands and score by the analytic friction margin.
        let scores = if scan.is_mesh()
            && let Ok(mesh) = capgrasp_sim::ObjectMesh::from_scan(&scan)
        {
            let config = EvalConfig {
                stage: Stage::Analytic,
                seed: p.seed,
                ..EvalConfig::default()
            };
            let sub = SubTask {
                parent: ctx,
                from: 0.3,
                to: 0.95,
            };
            let outcomes = capgrasp_sim::evaluate(&mesh, &in_cone, &config, &sub)?;
            let mut kept: Vec<(Grasp, f64)> = in_cone
                .into_iter()
                .zip(outcomes)
                .filter(|(_, o)| !o.collided())
                .map(|(g, o)| (g, o.quality))
                .collect();
            kept.sort_by(|a, b| b.1.total_cmp(&a.1));
            in_cone = kept.iter().map(|(g, _)| *g).collect();
            Some(kept.into_iter().map(|(_, s)| s).collect::<Vec<_>>())
        } else {
            None
        };
        in_cone.truncate(p.n);
        ctx.checkpoint(0.97, "storing")?;
        let grasps = in_cone
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let approach = g.approach().into_inner();
                NewGrasp {
                    score: scores.as_ref().map(|s| s[i]),
                    in_cone: Some(cone.contains(&approach)),
                    cone_angle_deg: Some(cone.angle_to(&approach).to_degrees()),
                    ..NewGrasp::from_pose(g)
                }
            })
            .collect();
        Ok(Sampled {
            project_id: object.project_id,
            object_id: object.id,
            constraint_id: p.constraint_id,
            name: p
                .name
                .clone()
                .unwrap_or_else(|| format!("{} x{}", p.method, p.n)),
            params: json!({
                "method": p.method,
                "n": p.n,
                "seed": p.seed,
                "cone": { "axis": [cone.axis().x, cone.axis().y, cone.axis().z], "half_angle_deg": cone.half_angle_deg() },
                "antipodal_pairs": pairs.len(),
                "collision_filtered": scores.is_some(),
            }),
            grasps,
            candidates: pairs.len(),
        })
    }

    async fn commit(&self, out: Sampled, cx: &mut CommitContext<'_>) -> Result<Value, JobFailure> {
        let new = NewGraspSet {
            project_id: out.project_id,
            object_id: out.object_id,
            constraint_id: out.constraint_id,
            name: out.name,
            method: "antipodal".into(),
            params: out.params,
            job_id: Some(cx.job_id.to_string()),
            partial: cx.partial,
            created_by: cx.created_by.and_then(|u| u.parse().ok()),
        };
        let set = insert_grasp_set(cx.conn, &new, &out.grasps).await?;
        Ok(
            json!({ "grasp_set_id": set.id, "grasps": out.grasps.len(), "candidates": out.candidates }),
        )
    }
}

/// `validate` guarantees one of the two cone sources; a payload edited in the database
/// behind the queue's back is refused here rather than panicking.
fn unreachable_cone() -> Result<Cone, capgrasp_models::GeometryError> {
    Cone::from_degrees(Vector3::zeros(), 0.0)
}

/// What antipodal pairs are drawn on: the solid when the mesh is closed, else a surface
/// sample with normals.
fn surface_of(
    scan: &capgrasp_scan::Scan,
    seed: u64,
) -> Result<Box<dyn Surface + Send>, JobFailure> {
    if scan.is_mesh()
        && let Ok(mesh) = Mesh::new(scan.points.clone(), scan.triangles.clone())
        && let Ok(solid) = SurfaceMesh::from_parts(vec![mesh])
    {
        return Ok(Box::new(solid));
    }
    let cloud = if scan.is_mesh() {
        scan.to_cloud(CLOUD_POINTS, seed)
    } else {
        scan.clone()
    };
    let Some(normals) = cloud.normals.clone() else {
        return Err(JobFailure::permanent(
            "the object is a point cloud without normals; antipodal sampling needs normals or a mesh",
        ));
    };
    CloudSurface::new(cloud.points.clone(), normals)
        .map(|s| Box::new(s) as Box<dyn Surface + Send>)
        .map_err(|e| JobFailure::permanent(format!("cannot sample this cloud: {e}")))
}

/// Roll `grasp` about its closing axis so its approach is the direction perpendicular to
/// that axis nearest to the cone axis; `None` when even that is outside the cone.
fn rolled_into_cone(grasp: &Grasp, contacts: &[Point3<f64>; 2], cone: &Cone) -> Option<Grasp> {
    let x = grasp.closing_axis().into_inner();
    let a = cone.axis().into_inner();
    let best = a - x * a.dot(&x);
    let best = nalgebra::Unit::try_new(best, 1e-9)?.into_inner();
    if !cone.contains(&best) {
        return None;
    }
    let centre = nalgebra::center(&contacts[0], &contacts[1]);
    let depth = (centre.coords - grasp.position).dot(&grasp.approach());
    // The same roll basis as `grasp_from_axis`.
    let helper = if x.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let b0 = x.cross(&helper).normalize();
    let b1 = x.cross(&b0);
    let roll = best.dot(&b1).atan2(best.dot(&b0));
    Some(grasp_from_axis(&x, &centre, roll, depth))
}

/// Maps a sub-computation's progress into `[from, to]` of the job's.
struct SubTask<'a> {
    parent: &'a JobContext,
    from: f64,
    to: f64,
}

impl Task for SubTask<'_> {
    fn progress(&self, fraction: f64, message: &str) {
        self.parent.progress(
            self.from + (self.to - self.from) * fraction.clamp(0.0, 1.0),
            message,
        );
    }

    fn is_cancelled(&self) -> bool {
        self.parent.is_cancelled()
    }

    fn checkpoint(&self, fraction: f64, message: &str) -> Result<(), Cancelled> {
        self.progress(fraction, message);
        if self.is_cancelled() {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }
}
