//! Loading a dataset's split into the models' in-memory [`TrainingSet`].

use std::path::Path;

use capgrasp_models::geometry::Grasp;
use capgrasp_models::task::{Silent, Task};
use capgrasp_models::train::GraspLabeler;
use capgrasp_models::{TrainingObject, TrainingSet, View};
use capgrasp_sim::EvalConfig;

use crate::error::DatasetError;
use crate::format::{Dataset, GraspSource, Split};
use crate::seeds;

/// Labels grasps on a dataset's objects with the simulator configuration that labelled
/// the dataset: the discriminator trainer's source of perturbed hard negatives.
/// Object indices are those of the [`TrainingSet`] loaded beside it.
pub struct SimLabeler {
    objects: Vec<(capgrasp_sim::ObjectMesh, EvalConfig)>,
}

impl GraspLabeler for SimLabeler {
    fn label(&self, object: usize, grasps: &[Grasp]) -> Vec<bool> {
        let Some((mesh, config)) = self.objects.get(object) else {
            return vec![false; grasps.len()];
        };
        // Silent: the trainer checkpoints between objects, and one object's few hundred
        // grasps take well under a second.
        match capgrasp_sim::evaluate(mesh, grasps, config, &Silent) {
            Ok(outcomes) => outcomes.iter().map(|o| o.success).collect(),
            Err(_) => vec![false; grasps.len()],
        }
    }
}

/// [`load_training_set`] plus a [`SimLabeler`] over the same objects, in the same order.
pub fn load_training_set_with_labeler(
    root: &Path,
    split: Split,
    task: &dyn Task,
) -> Result<(TrainingSet, SimLabeler), DatasetError> {
    let set = load_training_set(root, split, task)?;
    let ds = Dataset::open(root)?;
    let evaluator: EvalConfig = serde_json::from_value(ds.manifest.evaluator.clone())
        .map_err(|e| {
            DatasetError::BadInput(format!(
                "{}: the manifest's evaluator config cannot be read ({e}); imported datasets cannot label new grasps",
                root.display()
            ))
        })?;
    let mut objects = Vec::with_capacity(set.objects.len());
    for (i, obj) in set.objects.iter().enumerate() {
        task.checkpoint(
            i as f64 / set.objects.len().max(1) as f64,
            &format!("meshing {}", obj.name),
        )?;
        let entry = ds
            .manifest
            .objects
            .iter()
            .find(|e| e.name == obj.name)
            .ok_or_else(|| DatasetError::BadInput(format!("object {} vanished", obj.name)))?;
        let (vertices, triangles) = ds.object(entry)?.merged_parts();
        let mesh = capgrasp_sim::ObjectMesh::new(vertices, triangles)
            .map_err(|e| DatasetError::BadInput(format!("object {}: {e}", obj.name)))?;
        // The same per-object stage and evaluator seed stream as the generator's labels.
        let mut config = evaluator.clone();
        config.seed = seeds::mix(entry.seed, 5);
        config.stage = entry.label_stage;
        objects.push((mesh, config));
    }
    Ok((set, SimLabeler { objects }))
}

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

/// The network a training run produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Network {
    Sampler,
    Discriminator,
}

/// What [`train_network`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainRun {
    pub network: Network,
    /// The training split as loaded.
    pub summary: capgrasp_models::TrainingSetSummary,
    /// The full training config (defaults filled in), as recorded beside the weights.
    pub config: serde_json::Value,
    pub report: capgrasp_models::train::TrainReport,
}

/// Why a training run did not finish.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("cannot load dataset {path}: {source}")]
    Data { path: String, source: DatasetError },
    #[error("invalid training config: {0}")]
    Config(String),
    #[error(transparent)]
    Model(#[from] capgrasp_models::ModelError),
}

impl TrainError {
    /// Whether the caller's input (dataset, config) is at fault.
    pub fn is_bad_input(&self) -> bool {
        use capgrasp_models::ModelError as M;
        match self {
            TrainError::Data { source, .. } => {
                source.is_bad_input() || matches!(source, DatasetError::Io { .. })
            }
            TrainError::Config(_) => true,
            TrainError::Model(e) => {
                matches!(e, M::BadConfig(_) | M::BadTrainingSet(_) | M::BadInput(_))
            }
        }
    }
}

/// Trains `network` on the `train` split of the dataset at `data` and writes
/// checkpoints to `out` (resuming a checkpoint of the same config when `resume`).
/// `config` is a `SamplerTrainConfig` / `DiscriminatorTrainConfig` JSON (missing
/// fields take the small defaults). The discriminator gets perturbed hard negatives
/// labelled by the dataset's own simulator configuration. The one entry point of the
/// CLI's `capgrasp train` and the `train` job.
pub fn train_network(
    network: Network,
    data: &Path,
    config: Option<&serde_json::Value>,
    out: &Path,
    resume: bool,
    task: &dyn Task,
) -> Result<TrainRun, TrainError> {
    use capgrasp_models::train::{
        DiscriminatorTrainConfig, SamplerTrainConfig, train_discriminator, train_sampler,
    };
    fn parse<T: serde::de::DeserializeOwned + Default>(
        v: Option<&serde_json::Value>,
    ) -> Result<T, TrainError> {
        match v {
            None => Ok(T::default()),
            Some(v) => {
                serde_json::from_value(v.clone()).map_err(|e| TrainError::Config(e.to_string()))
            }
        }
    }
    let data_error = |source| TrainError::Data {
        path: data.display().to_string(),
        source,
    };
    match network {
        Network::Sampler => {
            let cfg: SamplerTrainConfig = parse(config)?;
            let set = load_training_set(data, Split::Train, task).map_err(data_error)?;
            let summary = set.validate()?;
            let report = train_sampler(&set, &cfg, out, resume, task)?;
            Ok(TrainRun {
                network,
                summary,
                config: serde_json::to_value(&cfg).unwrap_or_default(),
                report,
            })
        }
        Network::Discriminator => {
            let cfg: DiscriminatorTrainConfig = parse(config)?;
            let (set, labeler) =
                load_training_set_with_labeler(data, Split::Train, task).map_err(data_error)?;
            let summary = set.validate()?;
            let report = train_discriminator(&set, &cfg, Some(&labeler), out, resume, task)?;
            Ok(TrainRun {
                network,
                summary,
                config: serde_json::to_value(&cfg).unwrap_or_default(),
                report,
            })
        }
    }
}
