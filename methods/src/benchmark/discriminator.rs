//! How well the discriminator separates simulated successes from failures on objects it
//! never saw: ROC AUC over the held-out split's labelled grasps (issue bar: >= 0.85).
//!
//! Each object is seen as the samplers see it (its first rendered view, camera frame).
//! The discriminator judges grasps in the approach space of a cone, as it does while
//! sampling; a grasp is judged in the cone whose axis is its sector's centre (see
//! [`crate::sectors`]), so every grasp lies within one sector of the axis.

use std::path::Path;

use capgrasp_dataset::format::{Dataset, DecidingStage, Split};
use capgrasp_models::geometry::{Cone, Grasp};
use capgrasp_models::metrics::{accuracy, roc_auc};
use capgrasp_models::sampler::Sampler;
use capgrasp_models::task::Task;
use nalgebra::{Unit, Vector3};
use serde::Serialize;

use super::error::BenchError;
use crate::sectors::{SECTOR_COUNT, sector_of, sectors};

#[derive(Clone, Debug, Serialize)]
pub struct DiscriminatorReport {
    pub objects: usize,
    pub grasps: usize,
    pub successes: usize,
    /// ROC AUC of the network's scores against the simulator's labels; `None` with one
    /// class only.
    pub auc: Option<f64>,
    /// ROC AUC of the scores grasps are ranked by (the network's output smoothed over
    /// small pose perturbations, [`Sampler::smoothing`]).
    pub ranking_auc: Option<f64>,
    /// Grasps the simulator decided in its physics stage: the open hand did not collide
    /// and the fingers closed on the object, so the label is about the grip itself.
    pub contact_grasps: usize,
    /// ROC AUC of the network's scores over those grasps only: what the critic knows
    /// beyond collision checking. `None` with one class only.
    pub contact_auc: Option<f64>,
    /// Accuracy at the 0.5 threshold.
    pub accuracy: f64,
    /// Per object: name, grasps, AUC.
    pub per_object: Vec<(String, usize, Option<f64>)>,
}

/// Scores every labelled grasp of the first `max_objects` held-out objects of the dataset
/// at `dir` (at most `max_grasps` per object, in stored order) with `sampler`'s
/// discriminator.
pub fn discriminator_auc(
    dir: &Path,
    sampler: &Sampler,
    max_objects: Option<usize>,
    max_grasps: usize,
    task: &dyn Task,
) -> Result<DiscriminatorReport, BenchError> {
    let bad = |e: capgrasp_dataset::DatasetError| BenchError::BadInput(e.to_string());
    let dataset = Dataset::open(dir).map_err(bad)?;
    let entries: Vec<_> = dataset
        .completed()
        .filter(|e| e.split == Split::HeldOut)
        .take(max_objects.unwrap_or(usize::MAX))
        .collect();
    if entries.is_empty() {
        return Err(BenchError::BadInput(format!(
            "{} has no held-out objects",
            dir.display()
        )));
    }
    let axes: Vec<Unit<Vector3<f64>>> = sectors()
        .iter()
        .map(|s| Unit::new_normalize(Vector3::from(s.centre)))
        .collect();
    let (mut all_scores, mut all_labels, mut all_ranking) = (Vec::new(), Vec::new(), Vec::new());
    let (mut contact_scores, mut contact_labels) = (Vec::new(), Vec::new());
    let mut per_object = Vec::with_capacity(entries.len());
    for (i, entry) in entries.iter().enumerate() {
        task.checkpoint(
            i as f64 / entries.len() as f64,
            &format!("scoring {}", entry.name),
        )?;
        let data = dataset.object(entry).map_err(bad)?;
        let Some(view) = data.views.first() else {
            continue;
        };
        let frame = view.view_from_obj();
        let labelled: Vec<(Grasp, bool)> = data
            .grasps
            .iter()
            .take(max_grasps)
            .map(|g| (g.grasp.transformed_by(&frame), g.success))
            .collect();
        let mut by_sector: Vec<Vec<usize>> = vec![Vec::new(); SECTOR_COUNT];
        for (k, (g, _)) in labelled.iter().enumerate() {
            by_sector[sector_of(&g.approach())].push(k);
        }
        let mut scores = vec![0f32; labelled.len()];
        let mut ranking = vec![0f32; labelled.len()];
        for (sector, members) in by_sector.iter().enumerate() {
            if members.is_empty() {
                continue;
            }
            let cone = Cone::new(axes[sector].into_inner(), std::f64::consts::FRAC_PI_2)
                .map_err(|e| BenchError::BadInput(e.to_string()))?;
            let grasps: Vec<Grasp> = members.iter().map(|&k| labelled[k].0).collect();
            let s = sampler
                .scores_in_cone(&view.cloud, &cone, &grasps)
                .map_err(|e| BenchError::BadInput(format!("object {}: {e}", entry.name)))?;
            for (&k, v) in members.iter().zip(s) {
                scores[k] = v;
            }
            let r = sampler
                .ranking_scores_in_cone(&view.cloud, &cone, &grasps, sector as u64)
                .map_err(|e| BenchError::BadInput(format!("object {}: {e}", entry.name)))?;
            for (&k, v) in members.iter().zip(r) {
                ranking[k] = v;
            }
        }
        let labels: Vec<bool> = labelled.iter().map(|(_, l)| *l).collect();
        for (k, g) in data.grasps.iter().take(labelled.len()).enumerate() {
            if g.stage == DecidingStage::Physics {
                contact_scores.push(scores[k]);
                contact_labels.push(g.success);
            }
        }
        per_object.push((entry.name.clone(), labels.len(), roc_auc(&scores, &labels)));
        all_scores.extend(scores);
        all_ranking.extend(ranking);
        all_labels.extend(labels);
    }
    Ok(DiscriminatorReport {
        objects: per_object.len(),
        grasps: all_labels.len(),
        successes: all_labels.iter().filter(|&&l| l).count(),
        auc: roc_auc(&all_scores, &all_labels),
        ranking_auc: roc_auc(&all_ranking, &all_labels),
        contact_grasps: contact_labels.len(),
        contact_auc: roc_auc(&contact_scores, &contact_labels),
        accuracy: accuracy(&all_scores, &all_labels),
        per_object,
    })
}
