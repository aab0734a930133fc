//! `refine`: improve the grasps of a stored grasp set with the CAPGrasp discriminator
//! (`capgrasp_models::refine`: Metropolis-Hastings with or without the cone, or gradient
//! ascent projected into the cone), scored by the same discriminator, and store them as
//! a new grasp set (method `refine`, the input set's id in its params) in the job's
//! completion transaction.
//!
//! The work happens where the sampler refines: in the centred approach space of the
//! set's cone, on the object's cloud as the methods see it. The discriminator weights are
//! loaded on first use; without them enqueueing is a 422 that says so, and once they
//! appear in the weights folder the kind works without a restart.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use candle_core::Device;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use capgrasp_methods::method::{DEFAULT_CLOUD_POINTS, ObjectInput};
use capgrasp_models::conditioning::PreparedCloud;
use capgrasp_models::nets::Discriminator;
use capgrasp_models::refine::{
    GraspScorer, RefineConfig, ScoreSmoothing, gradient_ascent, metropolis_hastings,
    smoothed_scores,
};
use capgrasp_models::task::Task;
use capgrasp_models::{ApproachSpace, Cone, Grasp, ModelError, weights};
use capgrasp_store::BlobStore;
use capgrasp_store::constraints::{self, Frame};
use capgrasp_store::grasp_sets::{self, NewGrasp, NewGraspSet, ensure_method, insert_grasp_set};

use super::inputs::{constraint_in, grasp_set_in, object_in, read_object};
use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind, Reference};

/// The method name refined sets are stored under.
pub const REFINE_METHOD: &str = "refine";
/// Most refinement steps a job may ask for.
pub const MAX_STEPS: usize = 200;
/// Grasps refined in one batch (bounds the memory of one discriminator pass).
const CHUNK: usize = 256;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RefineMode {
    /// Metropolis-Hastings with D = 0 outside the cone (the paper's).
    Constrained,
    /// Metropolis-Hastings without the cone (Murali et al.).
    Unconstrained,
    /// Gradient ascent on D, projected back into the cone after every step.
    Gradient,
}

impl RefineMode {
    fn as_str(self) -> &'static str {
        match self {
            RefineMode::Constrained => "constrained",
            RefineMode::Unconstrained => "unconstrained",
            RefineMode::Gradient => "gradient",
        }
    }
}

fn default_steps() -> usize {
    20
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefinePayload {
    pub grasp_set_id: i64,
    pub mode: RefineMode,
    /// Metropolis-Hastings or gradient steps, 1..=200 (default 20).
    #[serde(default = "default_steps")]
    pub steps: usize,
    /// Seed of the object's cloud and of the Metropolis-Hastings proposals.
    #[serde(default)]
    pub seed: u64,
    /// Name of the new set (default: "<input name> refined (<mode>)").
    #[serde(default)]
    pub name: Option<String>,
}

pub struct Refine {
    blobs: BlobStore,
    weights_dir: Option<PathBuf>,
    discriminator: Mutex<Option<Arc<Discriminator>>>,
}

impl Refine {
    /// Objects are read from `blobs`; the discriminator from `weights_dir`
    /// (`discriminator.safetensors` + `discriminator.json`), when it is there.
    pub fn new(blobs: BlobStore, weights_dir: Option<PathBuf>) -> Self {
        Self {
            blobs,
            weights_dir,
            discriminator: Mutex::new(None),
        }
    }

    /// The discriminator, loaded once.
    fn discriminator(&self) -> Result<Arc<Discriminator>, String> {
        let Some(dir) = &self.weights_dir else {
            return Err(
                "refinement needs the discriminator weights, and this server has no weights folder configured"
                    .into(),
            );
        };
        let mut cached = self
            .discriminator
            .lock()
            .map_err(|_| "the discriminator cache is unusable after a panic".to_string())?;
        if let Some(d) = cached.as_ref() {
            return Ok(d.clone());
        }
        let d = weights::load_discriminator(dir, &Device::Cpu).map(Arc::new).map_err(|e| {
            format!(
                "refinement needs the discriminator weights ({} and {} in {}), which are not available: {e}",
                weights::DISCRIMINATOR_WEIGHTS,
                weights::DISCRIMINATOR_CONFIG,
                dir.display()
            )
        })?;
        *cached = Some(d.clone());
        Ok(d)
    }
}

pub struct Refined {
    project_id: i64,
    object_id: i64,
    constraint_id: Option<i64>,
    cone: Cone,
    name: String,
    params: Value,
    parent: i64,
    mode: RefineMode,
    grasps: Vec<NewGrasp>,
    mean_before: f64,
    mean_after: f64,
}

fn model_failure(e: ModelError) -> JobFailure {
    match e {
        ModelError::Cancelled(_) => JobFailure::Cancelled,
        other => JobFailure::permanent(format!("refinement failed: {other}")),
    }
}

fn mean(v: &[f32]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().map(|&s| f64::from(s)).sum::<f64>() / v.len() as f64
    }
}

/// One chunk's share of the job's progress.
struct ChunkTask<'a> {
    task: &'a dyn Task,
    from: f64,
    to: f64,
}

impl Task for ChunkTask<'_> {
    fn progress(&self, fraction: f64, message: &str) {
        self.task.progress(
            self.from + (self.to - self.from) * fraction.clamp(0.0, 1.0),
            message,
        );
    }

    fn is_cancelled(&self) -> bool {
        self.task.is_cancelled()
    }
}

/// The cone the set was made for: the snapshot it keeps, else its stored constraint,
/// else the inline cone its producer recorded in the set's params.
fn cone_of_set(
    set: &grasp_sets::GraspSet,
    stored: Option<&constraints::Constraint>,
) -> Result<Cone, JobFailure> {
    if let Some(snap) = &set.cone {
        return snap.cone().map_err(JobFailure::from);
    }
    if let Some(c) = stored {
        if c.frame != Frame::Object {
            return Err(JobFailure::permanent(format!(
                "constraint {} of grasp set {} is in the {:?} frame; refinement needs an object-frame cone",
                c.id, set.id, c.frame
            )));
        }
        return c.cone().map_err(JobFailure::from);
    }
    let cone = set.params.get("cone");
    let axis = cone
        .and_then(|c| c.get("axis"))
        .and_then(|a| serde_json::from_value::<[f64; 3]>(a.clone()).ok());
    let half = cone
        .and_then(|c| c.get("half_angle_deg"))
        .and_then(Value::as_f64);
    match (axis, half) {
        (Some(axis), Some(half)) => Cone::from_degrees(Vector3::from(axis), half).map_err(|e| {
            JobFailure::permanent(format!("grasp set {} records an invalid cone: {e}", set.id))
        }),
        _ => Err(JobFailure::permanent(format!(
            "grasp set {} has no approach cone (no constraint, no cone in its params); refinement works in a cone's approach space",
            set.id
        ))),
    }
}

impl JobKind for Refine {
    type Payload = RefinePayload;
    type Output = Refined;

    fn name(&self) -> &'static str {
        "refine"
    }

    fn validate(&self, p: &RefinePayload, _project: Option<&str>) -> Result<(), String> {
        if p.grasp_set_id <= 0 {
            return Err(format!(
                "grasp_set_id must be a grasp set id, got {}",
                p.grasp_set_id
            ));
        }
        if !(1..=MAX_STEPS).contains(&p.steps) {
            return Err(format!(
                "steps must be between 1 and {MAX_STEPS}, got {}",
                p.steps
            ));
        }
        self.discriminator().map(|_| ())
    }

    fn references(&self, p: &RefinePayload) -> Vec<Reference> {
        vec![Reference::GraspSet(p.grasp_set_id)]
    }

    fn run(&self, p: RefinePayload, ctx: &JobContext) -> Result<Refined, JobFailure> {
        let start = Instant::now();
        ctx.checkpoint(0.0, "loading the grasp set and its object")?;
        let id = p.grasp_set_id;
        let project = ctx.project_id().map(str::to_owned);
        let (set, records, object, stored) = ctx.read(|db| async move {
            let project = project.as_deref();
            let set = grasp_set_in(&db, project, id).await?;
            let records = grasp_sets::grasps_of(&db, id).await?;
            let object = object_in(&db, project, set.object_id).await?;
            let stored = match set.constraint_id {
                Some(c) => Some(constraint_in(&db, project, c).await?),
                None => None,
            };
            Ok::<_, capgrasp_store::StoreError>((set, records, object, stored))
        })?;
        if records.is_empty() {
            return Err(JobFailure::permanent(format!(
                "grasp set {id} has no grasps to refine"
            )));
        }
        let cone = cone_of_set(&set, stored.as_ref())?;
        let poses = records
            .iter()
            .map(|g| Grasp::from_wxyz(g.q, g.p))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| {
                JobFailure::permanent(format!("grasp set {id} holds an invalid pose: {e}"))
            })?;
        let disc = self.discriminator().map_err(JobFailure::permanent)?;
        let scan = read_object(&self.blobs, &object)?;
        ctx.checkpoint(0.02, "preparing the object")?;
        let cloud = ObjectInput::from_scan(&scan, DEFAULT_CLOUD_POINTS, p.seed).cloud;
        let prepared =
            PreparedCloud::new(&disc.config().backbone, &cloud).map_err(model_failure)?;
        let space = ApproachSpace::for_cone(&cone);
        let points = prepared.in_approach_space(&space);
        let device = Device::Cpu;
        let scorer = GraspScorer {
            discriminator: &disc,
            cloud: &points,
            grouping: &prepared.grouping,
            device: &device,
        };
        // The same cone in the approach space: axis -y.
        let cone_a = Cone::new(-Vector3::y(), cone.half_angle())
            .map_err(|e| JobFailure::permanent(format!("the set's cone is unusable: {e}")))?;
        let config = RefineConfig {
            mh_steps: p.steps,
            gradient_steps: p.steps,
            ..RefineConfig::default()
        };
        let starts: Vec<Grasp> = poses
            .iter()
            .map(|g| prepared.grasp_to_approach(&space, g))
            .collect();

        let chunks = starts.len().div_ceil(CHUNK);
        let mut before = Vec::with_capacity(starts.len());
        let mut refined = Vec::with_capacity(starts.len());
        for (k, chunk) in starts.chunks(CHUNK).enumerate() {
            let task = ChunkTask {
                task: ctx,
                from: 0.05 + 0.95 * k as f64 / chunks as f64,
                to: 0.05 + 0.95 * (k + 1) as f64 / chunks as f64,
            };
            // Scored before and after as the sampler scores its own grasps (smoothed), so
            // the means compare like with like and not the chain's inflated best.
            let smoothing = ScoreSmoothing::default();
            let outcome = (|| {
                let seed = p.seed ^ 0x5eed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                let scores = smoothed_scores(&scorer, chunk, &smoothing, seed ^ 0x5c0e, CHUNK)?;
                let out = match p.mode {
                    RefineMode::Constrained => {
                        metropolis_hastings(&scorer, chunk, Some(&cone_a), &config, seed, &task)
                    }
                    RefineMode::Unconstrained => {
                        metropolis_hastings(&scorer, chunk, None, &config, seed, &task)
                    }
                    RefineMode::Gradient => {
                        gradient_ascent(&scorer, chunk, Some(&cone_a), &config, &task)
                    }
                }?;
                let grasps: Vec<Grasp> = out.iter().map(|r| r.grasp).collect();
                let after = smoothed_scores(&scorer, &grasps, &smoothing, seed ^ 0x5c0f, CHUNK)?;
                Ok((scores, grasps.into_iter().zip(after).collect::<Vec<_>>()))
            })();
            match outcome {
                Ok((scores, out)) => {
                    before.extend(scores);
                    refined.extend(out);
                }
                // Cancelled with whole chunks done: keep them, stored as a partial set.
                Err(ModelError::Cancelled(_)) if !refined.is_empty() => break,
                Err(e) => return Err(model_failure(e)),
            }
        }

        let grasps: Vec<NewGrasp> = refined
            .iter()
            .map(|(grasp, score)| {
                let g = prepared.grasp_from_approach(&space, grasp);
                let v = g.approach();
                NewGrasp {
                    score: Some(f64::from(*score)),
                    in_cone: Some(cone.contains(&v)),
                    cone_angle_deg: Some(cone.angle_to(&v).to_degrees()),
                    ..NewGrasp::from_pose(&g)
                }
            })
            .collect();
        let after: Vec<f32> = refined.iter().map(|(_, s)| *s).collect();
        let (mean_before, mean_after) = (mean(&before), mean(&after));
        let axis = cone.axis();
        Ok(Refined {
            project_id: set.project_id,
            object_id: set.object_id,
            constraint_id: set.constraint_id,
            cone,
            name: p
                .name
                .clone()
                .unwrap_or_else(|| format!("{} refined ({})", set.name, p.mode.as_str())),
            params: json!({
                "refined_from": set.id,
                "parent_method": set.method,
                "mode": p.mode,
                "steps": p.steps,
                "seed": p.seed,
                "cone": { "axis": [axis.x, axis.y, axis.z], "half_angle_deg": cone.half_angle_deg() },
                "grasps_in": records.len(),
                "mean_score_before": mean_before,
                "mean_score_after": mean_after,
                "elapsed_ms": start.elapsed().as_secs_f64() * 1e3,
            }),
            parent: set.id,
            mode: p.mode,
            grasps,
            mean_before,
            mean_after,
        })
    }

    async fn commit(&self, out: Refined, cx: &mut CommitContext<'_>) -> Result<Value, JobFailure> {
        ensure_method(
            cx.conn,
            REFINE_METHOD,
            "Grasps of another set refined with the CAPGrasp discriminator",
        )
        .await?;
        let new = NewGraspSet {
            project_id: out.project_id,
            object_id: out.object_id,
            constraint_id: out.constraint_id,
            cone: Some(out.cone),
            name: out.name,
            method: REFINE_METHOD.into(),
            params: out.params,
            job_id: Some(cx.job_id.to_string()),
            partial: cx.partial,
            created_by: cx.created_by.and_then(|u| u.parse().ok()),
        };
        let set = insert_grasp_set(cx.conn, &new, &out.grasps).await?;
        Ok(json!({
            "grasp_set_id": set.id,
            "refined_from": out.parent,
            "mode": out.mode,
            "grasps": out.grasps.len(),
            "partial": cx.partial,
            "mean_score_before": out.mean_before,
            "mean_score_after": out.mean_after,
        }))
    }
}
