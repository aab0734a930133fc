//! `evaluate`: simulate every grasp of a grasp set on its object (`capgrasp_sim::evaluate`:
//! analytic stage, then physics) and store each grasp's outcome.

use serde::Deserialize;
use serde_json::{Value, json};

use capgrasp_models::Grasp;
use capgrasp_sim::{EvalConfig, ObjectMesh, Outcome, Stage};
use capgrasp_store::{BlobStore, grasp_sets};

use super::inputs::{grasp_set_in, object_in, read_object};
use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind, Reference};

pub struct Evaluate {
    blobs: BlobStore,
}

impl Evaluate {
    /// Objects' original files are read from `blobs`.
    pub fn new(blobs: BlobStore) -> Self {
        Self { blobs }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluatePayload {
    pub grasp_set_id: i64,
    /// `analytic`, `physics` or `both` (default).
    #[serde(default)]
    pub stage: Stage,
    /// Seed of the simulator's perturbations (outcomes are a pure function of it).
    #[serde(default)]
    pub seed: u64,
}

pub struct Evaluated {
    grasp_set_id: i64,
    stage: Stage,
    outcomes: Vec<(i64, Outcome)>,
}

impl JobKind for Evaluate {
    type Payload = EvaluatePayload;
    type Output = Evaluated;

    fn name(&self) -> &'static str {
        "evaluate"
    }

    fn validate(&self, payload: &EvaluatePayload, _project: Option<&str>) -> Result<(), String> {
        if payload.grasp_set_id <= 0 {
            return Err(format!(
                "grasp_set_id must be a grasp set id, got {}",
                payload.grasp_set_id
            ));
        }
        Ok(())
    }

    fn references(&self, payload: &EvaluatePayload) -> Vec<Reference> {
        vec![Reference::GraspSet(payload.grasp_set_id)]
    }

    fn run(&self, payload: EvaluatePayload, ctx: &JobContext) -> Result<Evaluated, JobFailure> {
        use capgrasp_models::task::Task;
        ctx.checkpoint(0.0, "loading the grasp set and its object")?;
        let id = payload.grasp_set_id;
        let project = ctx.project_id().map(str::to_owned);
        let (grasps, object) = ctx.read(|db| async move {
            let project = project.as_deref();
            let set = grasp_set_in(&db, project, id).await?;
            let grasps = grasp_sets::grasps_of(&db, id).await?;
            let object = object_in(&db, project, set.object_id).await?;
            Ok::<_, capgrasp_store::StoreError>((grasps, object))
        })?;
        let scan = read_object(&self.blobs, &object)?;
        if !scan.is_mesh() {
            return Err(JobFailure::permanent(format!(
                "object {} is a point cloud; simulated evaluation needs a mesh (OBJ, STL, or PLY with faces)",
                object.id
            )));
        }
        let mesh = ObjectMesh::from_scan(&scan).map_err(|e| {
            JobFailure::permanent(format!("object {} is not a usable mesh: {e}", object.id))
        })?;
        let poses = grasps
            .iter()
            .map(|g| Grasp::from_wxyz(g.q, g.p))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| {
                JobFailure::permanent(format!("grasp set {id} holds an invalid pose: {e}"))
            })?;
        let config = EvalConfig {
            stage: payload.stage,
            seed: payload.seed,
            ..EvalConfig::default()
        };
        let outcomes = capgrasp_sim::evaluate(&mesh, &poses, &config, ctx)?;
        Ok(Evaluated {
            grasp_set_id: id,
            stage: payload.stage,
            outcomes: grasps.iter().map(|g| g.id).zip(outcomes).collect(),
        })
    }

    async fn commit(
        &self,
        out: Evaluated,
        cx: &mut CommitContext<'_>,
    ) -> Result<Value, JobFailure> {
        let mut succeeded = 0usize;
        for (grasp_id, outcome) in &out.outcomes {
            succeeded += usize::from(outcome.success);
            let outcome = serde_json::to_string(outcome)
                .map_err(|e| JobFailure::permanent(format!("outcome not serialisable: {e}")))?;
            let updated = sqlx::query(
                "UPDATE grasps SET sim_outcome = ?1 WHERE id = ?2 AND grasp_set_id = ?3",
            )
            .bind(outcome)
            .bind(grasp_id)
            .bind(out.grasp_set_id)
            .execute(&mut *cx.conn)
            .await?;
            if updated.rows_affected() != 1 {
                return Err(JobFailure::permanent(format!(
                    "grasp {grasp_id} was deleted during the evaluation"
                )));
            }
        }
        let n = out.outcomes.len();
        Ok(json!({
            "grasp_set_id": out.grasp_set_id,
            "stage": out.stage,
            "evaluated": n,
            "succeeded": succeeded,
            "success_rate": if n == 0 { 0.0 } else { succeeded as f64 / n as f64 },
        }))
    }
}
