//! `capgrasp train sampler|discriminator --data DATASET --out DIR [--config FILE]`:
//! train a CAPGrasp network on a dataset made by `capgrasp dataset`, with a progress bar.

use std::path::PathBuf;

use super::progress::ProgressTask;
use capgrasp_dataset::training::{Network as TrainedNetwork, train_network};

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

pub fn run(args: Args) -> Result<Report, CliError> {
    let config = match &args.config {
        None => None,
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| {
                CliError::bad_input(format!("cannot read config {}: {e}", p.display()))
            })?;
            Some(
                serde_json::from_str::<serde_json::Value>(&text).map_err(|e| {
                    CliError::bad_input(format!("invalid config {}: {e}", p.display()))
                })?,
            )
        }
    };
    let network = match args.network {
        Network::Sampler => TrainedNetwork::Sampler,
        Network::Discriminator => TrainedNetwork::Discriminator,
    };
    // The bar draws on stderr (and not at all when it is not a terminal), so `--json`
    // output on stdout stays one object.
    let task = ProgressTask::new();
    let run = train_network(
        network,
        &args.data,
        config.as_ref(),
        &args.out,
        !args.restart,
        &task,
    )
    .map_err(|e| {
        if e.is_bad_input() {
            CliError::bad_input(e)
        } else {
            CliError::Failed(e.into())
        }
    })?;
    let (summary, report) = (&run.summary, &run.report);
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
        "config": run.config,
        "report": report,
    });
    Ok(Report { human, json })
}
