//! Loading a dataset's split into the models' in-memory [`TrainingSet`].

use std::path::Path;

use capgrasp_models::task::Task;
use capgrasp_models::{TrainingObject, TrainingSet, View};

use crate::error::DatasetError;
use crate::format::{Dataset, GraspSource, Split};

/// The completed objects of `split` as a [`TrainingSet`]. Views go in their centred
/// camera frame (`camera_from_object` includes the centring). Failed antipodal
/// candidates (near misses) become `hard_negatives`; the other grasps, with their
/// labels, go to `grasps` / `success`. Objects without views are left out.
pub fn load_training_set(
    root: &Path,
    split: Split,
    task: &dyn Task,
) -> Result<TrainingSet, DatasetError> {
    let ds = Dataset::open(root)?;
    let entries: Vec<_> = ds
        .completed()
        .filter(|e| e.split == split)
        .cloned()
        .collect();
    let mut objects = Vec::with_capacity(entries.len());
    for (i, e) in entries.iter().enumerate() {
        task.checkpoint(
            i as f64 / entries.len().max(1) as f64,
            &format!("reading {}", e.name),
        )?;
        let data = ds.object(e)?;
        let mut obj = TrainingObject {
            name: e.name.clone(),
            views: data
                .views
                .iter()
                .map(|v| View {
                    cloud: v.cloud.clone(),
                    camera_from_object: v.view_from_obj(),
                })
                .collect(),
            grasps: Vec::new(),
            success: Vec::new(),
            hard_negatives: Vec::new(),
        };
        for g in &data.grasps {
            if !g.success && g.source == GraspSource::Antipodal {
                obj.hard_negatives.push(g.grasp);
            } else {
                obj.grasps.push(g.grasp);
                obj.success.push(g.success);
            }
        }
        if !obj.views.is_empty() {
            objects.push(obj);
        }
    }
    let recipe = serde_json::json!({
        "dataset": root.display().to_string(),
        "split": split,
        "generator_version": ds.manifest.generator_version,
        "recipe": ds.manifest.recipe,
        "evaluator": ds.manifest.evaluator,
        "objects": objects.len(),
    });
    Ok(TrainingSet { objects, recipe })
}
