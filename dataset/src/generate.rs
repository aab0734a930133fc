//! Making a dataset: candidates, labels from capgrasp-sim, rendered views, one file per
//! object, in parallel over objects, resumable and deterministic for a recipe.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use nalgebra::Point3;
use rayon::prelude::*;
use serde::Serialize;

use capgrasp_models::Grasp;
use capgrasp_models::task::{Cancelled, Task};

use crate::antipodal::{antipodal_grasps_with, random_grasps_near};
use crate::camera::{fused_views, random_views};
use crate::error::DatasetError;
use crate::format::{
    DecidingStage, FORMAT_VERSION, GraspSource, LabelledGrasp, Manifest, ObjectData, ObjectEntry,
    verdict_code,
};
use crate::mesh::ObjectMesh;
use crate::recipe::{Excluded, Recipe};
use crate::seeds;
use crate::stats::{self, Stats};

/// What a generation run did.
#[derive(Clone, Debug, Serialize)]
pub struct GenerateReport {
    pub out_dir: String,
    pub objects: usize,
    /// Objects made by this run.
    pub generated: usize,
    /// Objects already complete from an earlier run (resume).
    pub skipped: usize,
    pub excluded: Vec<Excluded>,
    pub elapsed_s: f64,
    pub stats: Stats,
}

/// Forwards cancellation to the run's task and reports a sub-task's progress as
/// progress of the whole run.
struct ObjectTask<'a> {
    parent: &'a dyn Task,
    done: &'a AtomicUsize,
    total: usize,
    name: &'a str,
}

impl Task for ObjectTask<'_> {
    fn progress(&self, fraction: f64, message: &str) {
        let done = self.done.load(Ordering::Relaxed) as f64;
        let f = ((done + fraction.clamp(0.0, 1.0) * 0.9) / self.total as f64).min(1.0);
        self.parent
            .progress(f, &format!("{}: {message}", self.name));
    }

    fn is_cancelled(&self) -> bool {
        self.parent.is_cancelled()
    }
}

/// Candidates for one object: antipodal first, then random poses near the surface.
pub fn candidates(object: &ObjectMesh, recipe: &Recipe, seed: u64) -> Vec<(Grasp, GraspSource)> {
    let gripper = &recipe.evaluator.gripper;
    let n = recipe.grasps_per_object;
    let want = (n as f64 * recipe.antipodal_fraction).round() as usize;
    let anti = antipodal_grasps_with(
        object,
        gripper,
        want,
        seeds::mix(seed, 1),
        &recipe.antipodal,
    );
    let mut out: Vec<(Grasp, GraspSource)> = anti
        .into_iter()
        .map(|a| (a.grasp, GraspSource::Antipodal))
        .collect();
    let rest = n - out.len();
    out.extend(
        random_grasps_near(
            object,
            gripper,
            rest,
            recipe.negative_radius,
            seeds::mix(seed, 2),
        )
        .into_iter()
        .map(|g| (g, GraspSource::RandomNearSurface)),
    );
    out
}

/// The simulator's view of an object.
pub fn sim_object(object: &ObjectMesh) -> Result<capgrasp_sim::ObjectMesh, DatasetError> {
    let verts: Vec<Point3<f64>> = object
        .mesh
        .vertices
        .iter()
        .map(|v| v.cast::<f64>())
        .collect();
    capgrasp_sim::ObjectMesh::new(verts, object.mesh.triangles.clone())
        .map_err(|e| DatasetError::BadInput(format!("the simulator rejects the mesh: {e}")))
}

/// Labels grasps with capgrasp-sim.
pub fn label(
    object: &ObjectMesh,
    grasps: &[(Grasp, GraspSource)],
    config: &capgrasp_sim::EvalConfig,
    task: &dyn Task,
) -> Result<Vec<LabelledGrasp>, DatasetError> {
    let sim = sim_object(object)?;
    let poses: Vec<Grasp> = grasps.iter().map(|(g, _)| *g).collect();
    let outcomes = capgrasp_sim::evaluate(&sim, &poses, config, task)?;
    Ok(grasps
        .iter()
        .zip(outcomes)
        .map(|((g, source), o)| {
            let verdict = serde_json::to_value(o.verdict)
                .ok()
                .and_then(|v| v.as_str().map(verdict_code))
                .unwrap_or(8);
            LabelledGrasp {
                grasp: *g,
                success: o.success,
                stage: match o.decided_by {
                    capgrasp_sim::evaluate::DecidedBy::Analytic => DecidingStage::Analytic,
                    capgrasp_sim::evaluate::DecidedBy::Physics => DecidingStage::Physics,
                    capgrasp_sim::evaluate::DecidedBy::Input => DecidingStage::Input,
                },
                verdict,
                quality: o.quality as f32,
                source: *source,
            }
        })
        .collect())
}

/// Makes one object's data: load, candidates, labels, views.
pub fn make_object(
    entry: &ObjectEntry,
    recipe: &Recipe,
    task: &dyn Task,
) -> Result<ObjectData, DatasetError> {
    let object = entry.source.load()?;
    let cands = candidates(&object, recipe, entry.seed);
    let mut config = recipe.evaluator.clone();
    config.seed = seeds::mix(entry.seed, 3);
    config.stage = entry.label_stage;
    let grasps = label(&object, &cands, &config, task)?;
    task.checkpoint(0.95, "rendering views")?;
    let mut views = random_views(
        &object,
        &recipe.camera,
        recipe.views_per_object,
        seeds::mix(entry.seed, 4),
    );
    views.extend(fused_views(
        &object,
        recipe.fused_views_per_object,
        recipe.camera.points,
        recipe.fused_noise,
        seeds::mix(entry.seed, 5),
    ));
    Ok(ObjectData {
        parts: object.parts.clone(),
        grasps,
        views,
    })
}

/// The manifest a recipe gives.
pub fn manifest_for(recipe: &Recipe, objects: Vec<ObjectEntry>) -> Manifest {
    Manifest {
        format: "capgrasp-dataset".into(),
        format_version: FORMAT_VERSION,
        generator_version: crate::procedural::GENERATOR_VERSION,
        writer: format!("capgrasp-dataset {}", env!("CARGO_PKG_VERSION")),
        recipe: serde_json::to_value(recipe).expect("recipe serialises"),
        evaluator: serde_json::to_value(&recipe.evaluator).expect("config serialises"),
        objects,
    }
}

/// Generates (or resumes) the dataset of `recipe` into `out_dir`.
///
/// Objects already written by an earlier run with the same recipe are kept; a folder
/// holding another recipe's dataset is refused. Each object file is written atomically,
/// so a cancelled or killed run leaves only complete objects. The result is the same
/// for a recipe whatever the number of threads or interruptions.
pub fn generate(
    recipe: &Recipe,
    out_dir: &Path,
    task: &dyn Task,
) -> Result<GenerateReport, DatasetError> {
    let start = Instant::now();
    recipe.validate()?;
    task.checkpoint(0.0, "listing objects")?;
    let (entries, excluded) = recipe.expand()?;
    if entries.is_empty() {
        return Err(DatasetError::BadInput(
            "the recipe selects no usable objects".into(),
        ));
    }
    let manifest = manifest_for(recipe, entries);
    let objects_dir = out_dir.join("objects");
    std::fs::create_dir_all(&objects_dir).map_err(|e| DatasetError::io(&objects_dir, e))?;
    if out_dir.join("manifest.json").is_file() {
        let old = Manifest::read(out_dir)?;
        if old.recipe != manifest.recipe
            || old.objects != manifest.objects
            || old.generator_version != manifest.generator_version
        {
            return Err(DatasetError::RecipeMismatch(out_dir.display().to_string()));
        }
    } else {
        manifest.write(out_dir)?;
    }
    let total = manifest.objects.len();
    // Resume: complete files stay; anything half-written is redone.
    let todo: Vec<&ObjectEntry> = manifest
        .objects
        .iter()
        .filter(|e| {
            let f = e.file(out_dir);
            !(f.is_file() && ObjectData::read(&f).is_ok())
        })
        .collect();
    let skipped = total - todo.len();
    let done = AtomicUsize::new(skipped);
    task.checkpoint(
        skipped as f64 / total as f64,
        &format!("{skipped} of {total} objects already done"),
    )?;
    todo.par_iter()
        .try_for_each(|entry| -> Result<(), DatasetError> {
            if task.is_cancelled() {
                return Err(Cancelled.into());
            }
            let sub = ObjectTask {
                parent: task,
                done: &done,
                total,
                name: &entry.name,
            };
            let data = make_object(entry, recipe, &sub)?;
            data.write(&entry.file(out_dir))?;
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            task.checkpoint(d as f64 / total as f64, &format!("{d}/{total} objects"))?;
            Ok(())
        })?;
    task.checkpoint(1.0, "computing statistics")?;
    let stats = stats::compute(out_dir, &manifest)?;
    stats::write(out_dir, &stats)?;
    Ok(GenerateReport {
        out_dir: out_dir.display().to_string(),
        objects: total,
        generated: total - skipped,
        skipped,
        excluded,
        elapsed_s: start.elapsed().as_secs_f64(),
        stats,
    })
}
