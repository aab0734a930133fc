//! The in-memory training set every trainer in this crate consumes.
//!
//! `capgrasp-models` cannot depend on the dataset crate (it depends on us), so the
//! dataset crate provides a loader from its on-disk format into these types.
//!
//! Frames: grasps are in the OBJECT frame; each view's cloud is in that view's CAMERA
//! frame (y up, looking along -z), and `camera_from_object` maps object-frame poses into
//! it. A full (non-view) cloud is a view with the identity transform.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use crate::geometry::Grasp;

/// One observation of an object: a point cloud and where the camera was.
#[derive(Clone, Debug)]
pub struct View {
    /// Points in the camera frame, metres. Any count >= 1; trainers resample to the
    /// configured number of points (farthest point sampling after a seeded shuffle).
    pub cloud: Vec<Point3<f32>>,
    /// Object frame -> camera frame.
    pub camera_from_object: Isometry3<f64>,
}

/// One object with its views and labelled grasps.
#[derive(Clone, Debug)]
pub struct TrainingObject {
    /// A stable name (file stem, procedural id); used for the train/validation split
    /// recorded next to checkpoints.
    pub name: String,
    pub views: Vec<View>,
    /// Grasps in the object frame: simulated successes and simulated failures.
    pub grasps: Vec<Grasp>,
    /// `success[i]` is the simulated outcome of `grasps[i]`.
    pub success: Vec<bool>,
    /// Optional pre-labelled hard negatives (object frame): perturbed copies of
    /// successes that the simulator found to fail. Used by the discriminator trainer
    /// when no on-line labeller is given.
    pub hard_negatives: Vec<Grasp>,
}

impl TrainingObject {
    pub fn positives(&self) -> impl Iterator<Item = &Grasp> {
        self.grasps
            .iter()
            .zip(&self.success)
            .filter(|(_, s)| **s)
            .map(|(g, _)| g)
    }

    pub fn failures(&self) -> impl Iterator<Item = &Grasp> {
        self.grasps
            .iter()
            .zip(&self.success)
            .filter(|(_, s)| !**s)
            .map(|(g, _)| g)
    }
}

/// A whole training set plus a free-form description of how it was made (generator
/// version, object sources, seeds); the recipe is copied next to every checkpoint.
#[derive(Clone, Debug, Default)]
pub struct TrainingSet {
    pub objects: Vec<TrainingObject>,
    pub recipe: serde_json::Value,
}

/// Counts reported before training starts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingSetSummary {
    pub objects: usize,
    pub views: usize,
    pub positives: usize,
    pub failures: usize,
    pub hard_negatives: usize,
}

impl TrainingSet {
    /// Reject sets a trainer cannot use, with a message naming the offending object.
    pub fn validate(&self) -> Result<TrainingSetSummary, ModelError> {
        if self.objects.is_empty() {
            return Err(ModelError::BadTrainingSet(
                "the training set has no objects".into(),
            ));
        }
        let mut s = TrainingSetSummary {
            objects: self.objects.len(),
            ..Default::default()
        };
        for o in &self.objects {
            let bad =
                |why: String| ModelError::BadTrainingSet(format!("object {:?}: {why}", o.name));
            if o.grasps.len() != o.success.len() {
                return Err(bad(format!(
                    "{} grasps but {} labels",
                    o.grasps.len(),
                    o.success.len()
                )));
            }
            if o.views.is_empty() {
                return Err(bad("has no views".into()));
            }
            for (i, v) in o.views.iter().enumerate() {
                if v.cloud.is_empty() {
                    return Err(bad(format!("view {i} has an empty cloud")));
                }
                if !v
                    .cloud
                    .iter()
                    .all(|p| p.coords.iter().all(|c| c.is_finite()))
                {
                    return Err(bad(format!("view {i} has non-finite points")));
                }
            }
            if !o
                .grasps
                .iter()
                .chain(&o.hard_negatives)
                .all(Grasp::is_finite)
            {
                return Err(bad("has a non-finite grasp".into()));
            }
            s.views += o.views.len();
            s.positives += o.positives().count();
            s.failures += o.failures().count();
            s.hard_negatives += o.hard_negatives.len();
        }
        if s.positives == 0 {
            return Err(ModelError::BadTrainingSet(
                "the training set has no successful grasps".into(),
            ));
        }
        Ok(s)
    }

    /// Split object indices into (train, validation) with a seeded shuffle; at least one
    /// object lands on each side when there are two or more.
    pub fn split(&self, validation_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
        use rand::{SeedableRng, seq::SliceRandom};
        let mut idx: Vec<usize> = (0..self.objects.len()).collect();
        idx.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
        let n = idx.len();
        let mut n_val = (n as f64 * validation_fraction.clamp(0.0, 0.9)).round() as usize;
        if n >= 2 {
            n_val = n_val.clamp(1, n - 1);
        } else {
            n_val = 0;
        }
        let val = idx.split_off(n - n_val);
        (idx, val)
    }
}
