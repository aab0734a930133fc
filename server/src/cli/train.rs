//! `capgrasp train sampler|discriminator --data DATASET --out DIR [--config FILE]`:
//! train a CAPGrasp network on a dataset made by `capgrasp dataset`, with a progress bar.

use std::path::{Path, PathBuf};

use super::progress::ProgressTask;
use capgrasp_dataset::format::Split;
use capgrasp_dataset::training::load_training_set;
use capgrasp_models::ModelError;
use capgrasp_models::train::{
    DiscriminatorTrainConfig, SamplerTrainConfig, TrainReport, train_discriminator, train_sampler,
};

use super::{CliError, Report};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Network {
    Sampler,
    Discriminator,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Which network to train.
    #[arg(value_enum)]
    pub network: Network,
    /// Dataset folder (with manifest.json) made by the dataset generator; its `train` split is used.
    #[arg(long)]
    pub data: PathBuf,
    /// Training config JSON (SamplerTrainConfig / DiscriminatorTrainConfig; missing
    /// fields take the small defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder for checkpoints (safetensors + config + data recipe).
    #[arg(long)]
    pub out: PathBuf,
    /// Start from scratch even if OUT holds a checkpoint of the same config.
    #[arg(long)]
    pub restart: bool,
}

fn read_config<T: serde::de::DeserializeOwned + Default>(
    path: Option<&Path>,
) -> Result<T, CliError> {
    let Some(p) = path else {
        return Ok(T::default());
    };
    let text = std::fs::read_to_string(p)
        .map_err(|e| CliError::bad_input(format!("cannot read config {}: {e}", p.display())))?;
    serde_json::from_str(&text)
        .map_err(|e| CliError::bad_input(format!("invalid config {}: {e}", p.display())))
}

fn model_error(e: ModelError) -> CliError {
    match e {
        ModelError::BadConfig(_) | ModelError::BadTrainingSet(_) | ModelError::BadInput(_) => {
            CliError::bad_input(e)
        }
        other => CliError::Failed(other.into()),
    }
}

pub fn run(args: Args) -> Result<Report, CliError> {
    // The bar draws on stderr (and not at all when it is not a terminal), so `--json`
    // output on stdout stays one object.
    let task = ProgressTask::new();
    // The dataset crate's loader: stored views, labels, antipodal failures as hard negatives.
    let set = load_training_set(&args.data, Split::Train, &task).map_err(|e| {
        CliError::bad_input(format!("cannot load dataset {}: {e}", args.data.display()))
    })?;
    let summary = set.validate().map_err(model_error)?;
    let resume = !args.restart;
    let (report, config): (TrainReport, serde_json::Value) = match args.network {
        Network::Sampler => {
            let cfg: SamplerTrainConfig = read_config(args.config.as_deref())?;
            let r = train_sampler(&set, &cfg, &args.out, resume, &task).map_err(model_error)?;
            (r, serde_json::to_value(&cfg).unwrap_or_default())
        }
        Network::Discriminator => {
            let cfg: DiscriminatorTrainConfig = read_config(args.config.as_deref())?;
            let r = train_discriminator(&set, &cfg, None, &args.out, resume, &task)
                .map_err(model_error)?;
            (r, serde_json::to_value(&cfg).unwrap_or_default())
        }
    };
    task.finish();
    let mut human = format!(
        "trained the {:?} on {} objects ({} positives, {} failures, {} hard negatives) in {:.0} s; checkpoints in {}\n",
        args.network, summary.objects, summary.positives, summary.failures, summary.hard_negatives, report.elapsed_s, args.out.display()
    )
    .to_lowercase();
    human.push_str("epoch  train_loss  val_loss  lr        val_auc\n");
    for e in &report.epochs {
        human.push_str(&format!(
            "{:>5}  {:>10.5}  {:>8.5}  {:.2e}  {}\n",
            e.epoch,
            e.train_loss,
            e.validation_loss,
            e.learning_rate,
            e.validation_auc
                .map_or("-".to_string(), |a| format!("{a:.3}"))
        ));
    }
    let json = serde_json::json!({
        "network": format!("{:?}", args.network).to_lowercase(),
        "out": args.out.display().to_string(),
        "summary": summary,
        "config": config,
        "report": report,
    });
    Ok(Report { human, json })
}
