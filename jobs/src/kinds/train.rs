//! `train`: train the CAPGrasp sampler (CVAE) or discriminator on a dataset made by
//! `generate-dataset`, with the function behind `capgrasp train`
//! (`capgrasp_dataset::training::train_network`: the dataset's train split, then
//! `capgrasp_models::train::train_sampler` / `train_discriminator`, the latter with
//! simulator-labelled perturbed hard negatives).
//!
//! Datasets are read from, and checkpoints written to, the job's project's folder
//! (`<data_dir>/projects/<project>/{datasets,weights}`, see
//! [`super::dataset::project_dir`]). Checkpoints go to `weights/<out>` after every epoch; a cancelled job stops
//! at its next step and leaves the last epoch's checkpoint, which the next job with the
//! same configuration (and `restart: false`) continues.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use capgrasp_dataset::DatasetError;
use capgrasp_dataset::training::{Network as TrainedNetwork, TrainError, train_network};
use capgrasp_models::ModelError;
use capgrasp_models::train::{DiscriminatorTrainConfig, SamplerTrainConfig, TrainReport};

use super::dataset::{check_name, datasets_dir, project_dir};
use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Network {
    Sampler,
    Discriminator,
}

impl From<Network> for TrainedNetwork {
    fn from(n: Network) -> Self {
        match n {
            Network::Sampler => TrainedNetwork::Sampler,
            Network::Discriminator => TrainedNetwork::Discriminator,
        }
    }
}

impl Network {
    fn as_str(self) -> &'static str {
        match self {
            Network::Sampler => "sampler",
            Network::Discriminator => "discriminator",
        }
    }

    /// The trainer's state file in the checkpoint folder (epochs done, loss history),
    /// named by `capgrasp_models::train`.
    fn state_file(self) -> &'static str {
        match self {
            Network::Sampler => "sampler_state.json",
            Network::Discriminator => "discriminator_state.json",
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainPayload {
    pub network: Network,
    /// A dataset name of the job's project; its `train` split is used.
    pub dataset: String,
    /// Checkpoint folder name under the project's `weights` folder.
    pub out: String,
    /// `SamplerTrainConfig` / `DiscriminatorTrainConfig` JSON; missing fields take the
    /// small defaults.
    #[serde(default)]
    pub config: Option<Value>,
    /// Start from scratch even when `out` holds a checkpoint of the same configuration.
    #[serde(default)]
    pub restart: bool,
}

/// The network's configuration, parsed and checked.
enum Config {
    Sampler(SamplerTrainConfig),
    Discriminator(DiscriminatorTrainConfig),
}

impl Config {
    fn parse(network: Network, given: Option<&Value>) -> Result<Self, String> {
        let given = given.cloned().unwrap_or_else(|| json!({}));
        if !given.is_object() {
            return Err("config must be a JSON object".into());
        }
        let (config, echo) = match network {
            Network::Sampler => {
                let c: SamplerTrainConfig =
                    serde_json::from_value(given.clone()).map_err(|e| format!("config: {e}"))?;
                let echo = serde_json::to_value(&c).map_err(|e| e.to_string())?;
                (Config::Sampler(c), echo)
            }
            Network::Discriminator => {
                let c: DiscriminatorTrainConfig =
                    serde_json::from_value(given.clone()).map_err(|e| format!("config: {e}"))?;
                let echo = serde_json::to_value(&c).map_err(|e| e.to_string())?;
                (Config::Discriminator(c), echo)
            }
        };
        // A misspelt field would silently train with its default: refuse it.
        let parses = |v: &Value| match network {
            Network::Sampler => serde_json::from_value::<SamplerTrainConfig>(v.clone()).is_ok(),
            Network::Discriminator => {
                serde_json::from_value::<DiscriminatorTrainConfig>(v.clone()).is_ok()
            }
        };
        let unknown = unknown_fields(&given, &echo, &parses);
        if !unknown.is_empty() {
            return Err(format!("unknown config field(s): {}", unknown.join(", ")));
        }
        let (training, backbone) = match &config {
            Config::Sampler(c) => (&c.training, &c.model.backbone),
            Config::Discriminator(c) => (&c.training, &c.model.backbone),
        };
        training
            .validate()
            .and_then(|()| backbone.validate())
            .map_err(|e| format!("config: {e}"))?;
        Ok(config)
    }

    fn to_json(&self) -> Value {
        match self {
            Config::Sampler(c) => serde_json::to_value(c),
            Config::Discriminator(c) => serde_json::to_value(c),
        }
        .unwrap_or(Value::Null)
    }
}

/// Fields of `given` that the config type does not know. The config types fill in
/// defaults and ignore unknown keys; a key missing from the re-serialised config
/// (`echo`) is unknown when the config still parses with it set to a bool and to a
/// string (a real field accepts at most one of those).
fn unknown_fields(given: &Value, echo: &Value, parses: &dyn Fn(&Value) -> bool) -> Vec<String> {
    fn walk(
        root: &Value,
        given: &Value,
        echo: Option<&Value>,
        pointer: &str,
        parses: &dyn Fn(&Value) -> bool,
        out: &mut Vec<String>,
    ) {
        match given {
            Value::Object(fields) => {
                for (key, value) in fields {
                    let here = format!("{pointer}/{key}");
                    let echoed = echo.and_then(|e| e.get(key));
                    if echoed.is_none() && echo.is_some() {
                        let accepts = |probe: Value| {
                            let mut v = root.clone();
                            if let Some(slot) = v.pointer_mut(&here) {
                                *slot = probe;
                            }
                            parses(&v)
                        };
                        if accepts(Value::Bool(true)) && accepts(Value::String("?".into())) {
                            out.push(here.trim_start_matches('/').replace('/', "."));
                            continue;
                        }
                    }
                    walk(root, value, echoed, &here, parses, out);
                }
            }
            Value::Array(items) => {
                for (i, value) in items.iter().enumerate() {
                    let echoed = echo.and_then(|e| e.get(i));
                    walk(root, value, echoed, &format!("{pointer}/{i}"), parses, out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(given, given, Some(echo), "", parses, &mut out);
    out
}

pub struct Train {
    data_dir: PathBuf,
}

impl Train {
    /// Datasets are read from `<project folder>/datasets`, checkpoints written to
    /// `<project folder>/weights`.
    pub fn new(data_dir: &Path) -> Self {
        Self {
            data_dir: data_dir.to_path_buf(),
        }
    }

    /// Where the checkpoints named `out` of a job in `project` live.
    pub fn weights_dir(&self, project: Option<&str>, out: &str) -> Result<PathBuf, String> {
        check_name("weights name (out)", out)?;
        Ok(project_dir(&self.data_dir, project)?
            .join("weights")
            .join(out))
    }

    /// Where the dataset `name` of a job in `project` lives.
    fn dataset_dir(&self, project: Option<&str>, name: &str) -> Result<PathBuf, String> {
        check_name("dataset name", name)?;
        Ok(datasets_dir(&self.data_dir, project)?.join(name))
    }
}

pub struct Trained {
    network: Network,
    dataset: String,
    out: String,
    config: Value,
    summary: Value,
    report: TrainReport,
    partial: bool,
}

fn train_failure(e: TrainError, dataset: &str) -> JobFailure {
    match e {
        TrainError::Model(ModelError::Cancelled(_))
        | TrainError::Data {
            source: DatasetError::Cancelled(_),
            ..
        } => JobFailure::Cancelled,
        // A full disk or a file being replaced may pass.
        TrainError::Model(ModelError::Io { .. }) => JobFailure::retryable(e),
        // Paths on the server are not the client's business: name the dataset instead.
        TrainError::Data { source, .. } => {
            JobFailure::permanent(format!("cannot load dataset {dataset:?}: {source}"))
        }
        other => JobFailure::permanent(other),
    }
}

/// The epochs a cancelled run checkpointed, from the trainer's state file.
fn checkpointed_report(dir: &Path, network: Network) -> TrainReport {
    let state: Value = std::fs::read_to_string(dir.join(network.state_file()))
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or(Value::Null);
    TrainReport {
        epochs: state
            .get("history")
            .and_then(|h| serde_json::from_value(h.clone()).ok())
            .unwrap_or_default(),
        elapsed_s: state
            .get("elapsed_s")
            .and_then(Value::as_f64)
            .unwrap_or(0.0),
        ..TrainReport::default()
    }
}

impl JobKind for Train {
    type Payload = TrainPayload;
    type Output = Trained;

    fn name(&self) -> &'static str {
        "train"
    }

    /// One training at a time: it uses every core, and two runs must not write one
    /// checkpoint folder.
    fn concurrency_limit(&self) -> Option<u32> {
        Some(1)
    }

    fn heavy(&self) -> bool {
        true
    }

    fn validate(&self, p: &TrainPayload, project: Option<&str>) -> Result<(), String> {
        let data = self.dataset_dir(project, &p.dataset)?;
        self.weights_dir(project, &p.out)?;
        Config::parse(p.network, p.config.as_ref())?;
        if !data.join("manifest.json").is_file() {
            return Err(format!(
                "no dataset {:?} in this project: make it first with a generate-dataset job",
                p.dataset
            ));
        }
        Ok(())
    }

    fn run(&self, p: TrainPayload, ctx: &JobContext) -> Result<Trained, JobFailure> {
        // Checked at enqueue; checked again in case the config types changed since.
        Config::parse(p.network, p.config.as_ref()).map_err(JobFailure::permanent)?;
        let data = self
            .dataset_dir(ctx.project_id(), &p.dataset)
            .map_err(JobFailure::permanent)?;
        let out = self
            .weights_dir(ctx.project_id(), &p.out)
            .map_err(JobFailure::permanent)?;
        let trained = train_network(
            p.network.into(),
            &data,
            p.config.as_ref(),
            &out,
            !p.restart,
            ctx,
        );
        let run = match trained {
            Ok(run) => run,
            Err(TrainError::Model(ModelError::Cancelled(_))) => {
                // The last epoch's checkpoint stays; report what it holds.
                let config = Config::parse(p.network, p.config.as_ref())
                    .map(|c| c.to_json())
                    .unwrap_or(Value::Null);
                return Ok(Trained {
                    network: p.network,
                    dataset: p.dataset,
                    out: p.out,
                    config,
                    summary: Value::Null,
                    report: checkpointed_report(&out, p.network),
                    partial: true,
                });
            }
            Err(e) => return Err(train_failure(e, &p.dataset)),
        };
        Ok(Trained {
            network: p.network,
            dataset: p.dataset,
            out: p.out,
            config: run.config,
            summary: serde_json::to_value(run.summary).unwrap_or(Value::Null),
            report: run.report,
            partial: false,
        })
    }

    async fn commit(&self, t: Trained, cx: &mut CommitContext<'_>) -> Result<Value, JobFailure> {
        let last = t.report.epochs.last();
        Ok(json!({
            "network": t.network.as_str(),
            "dataset": t.dataset,
            "out": t.out,
            "partial": t.partial || cx.partial,
            "epochs_done": t.report.epochs.len(),
            "final_train_loss": last.map(|e| e.train_loss),
            "final_validation_loss": last.map(|e| e.validation_loss),
            "elapsed_s": t.report.elapsed_s,
            "summary": t.summary,
            "config": t.config,
            "report": t.report,
        }))
    }
}
