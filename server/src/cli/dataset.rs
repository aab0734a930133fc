//! `capgrasp dataset generate|stats|import-acronym`: make, summarise and import
//! grasp datasets (see docs/datasets.md).

use std::path::PathBuf;

use super::progress::ProgressTask;
use capgrasp_dataset::acronym::import_acronym;
use capgrasp_dataset::{DatasetError, ObjectSource, Recipe, generate, stats};

use super::{CliError, Report};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: Sub,
}

#[derive(clap::Subcommand, Debug)]
pub enum Sub {
    /// Generate (or resume) a labelled dataset.
    Generate(GenerateArgs),
    /// Print the statistics of a dataset folder.
    Stats {
        /// The dataset folder (with manifest.json).
        dir: PathBuf,
    },
    /// Import ACRONYM grasp files (.h5) with their meshes.
    ImportAcronym(ImportArgs),
}

#[derive(clap::Args, Debug)]
pub struct GenerateArgs {
    /// Training objects: `procedural:N`, a folder of meshes, or mesh files. Without
    /// --objects and --recipe, the default recipe (docs/datasets.md) is used.
    #[arg(long, num_args = 1..)]
    pub objects: Vec<String>,
    /// Held-out objects, same forms as --objects.
    #[arg(long, num_args = 1..)]
    pub held_out: Vec<String>,
    /// Metres per file unit for mesh files and folders.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// A recipe JSON file (flags given on the command line override it).
    #[arg(long)]
    pub recipe: Option<PathBuf>,
    /// Output folder; an interrupted run resumes where it stopped.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long)]
    pub grasps_per_object: Option<usize>,
    #[arg(long)]
    pub views: Option<usize>,
    /// Share of objects labelled with the physics stage (the others analytically only).
    #[arg(long)]
    pub physics_fraction: Option<f64>,
    /// Fused-scan clouds (whole outer surface) per object, after the camera views.
    #[arg(long)]
    pub fused_views: Option<usize>,
    /// Start from a named recipe: `generalisation` (shape families with whole families
    /// held out; docs/datasets.md). Sized by --train-objects and --held-out-per-family.
    #[arg(long, value_parser = ["generalisation"])]
    pub preset: Option<String>,
    /// With --preset generalisation: training objects.
    #[arg(long, default_value_t = 1500)]
    pub train_objects: usize,
    /// With --preset generalisation: held-out objects per family.
    #[arg(long, default_value_t = 3)]
    pub held_out_per_family: usize,
}

#[derive(clap::Args, Debug)]
pub struct ImportArgs {
    /// ACRONYM .h5 grasp files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Folder to look for the meshes in (default: beside each .h5 file).
    #[arg(long)]
    pub meshes: Option<PathBuf>,
    #[arg(long)]
    pub out: PathBuf,
    /// Rendered views per object.
    #[arg(long, default_value_t = 20)]
    pub views: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn dataset_error(e: DatasetError) -> CliError {
    if e.is_bad_input() {
        CliError::bad_input(e)
    } else {
        CliError::Failed(e.into())
    }
}

fn build_recipe(a: &GenerateArgs) -> Result<Recipe, CliError> {
    let mut recipe = match (&a.recipe, a.preset.as_deref()) {
        (Some(_), Some(_)) => {
            return Err(CliError::bad_input(
                "give either --recipe or --preset, not both",
            ));
        }
        (None, Some(_)) => Recipe::generalisation(a.train_objects, a.held_out_per_family),
        (Some(p), None) => {
            let text = std::fs::read_to_string(p).map_err(|e| {
                CliError::bad_input(format!("cannot read recipe {}: {e}", p.display()))
            })?;
            serde_json::from_str(&text)
                .map_err(|e| CliError::bad_input(format!("invalid recipe {}: {e}", p.display())))?
        }
        (None, None) if a.objects.is_empty() => Recipe::default_recipe(),
        (None, None) => Recipe::default(),
    };
    let parse = |v: &[String]| -> Result<Vec<ObjectSource>, CliError> {
        v.iter()
            .map(|s| ObjectSource::parse(s, a.scale).map_err(dataset_error))
            .collect()
    };
    if !a.objects.is_empty() {
        recipe.train = parse(&a.objects)?;
        recipe.held_out = parse(&a.held_out)?;
    } else if !a.held_out.is_empty() {
        recipe.held_out = parse(&a.held_out)?;
    }
    if let Some(s) = a.seed {
        recipe.seed = s;
    }
    if let Some(n) = a.grasps_per_object {
        recipe.grasps_per_object = n;
    }
    if let Some(v) = a.views {
        recipe.views_per_object = v;
    }
    if let Some(f) = a.physics_fraction {
        recipe.physics_fraction = f;
    }
    if let Some(v) = a.fused_views {
        recipe.fused_views_per_object = v;
    }
    Ok(recipe)
}

fn stats_human(s: &stats::Stats) -> String {
    format!(
        "{} objects ({} complete): train {} objects, {} grasps, success {:.1}%; held out {} objects, {} grasps, success {:.1}%\n\
         grasps per object {:.0}..{:.0} (mean {:.1}), views per object {:.0}..{:.0}\n\
         by stage {:?}\nby source {:?}\napproach angle to the view direction ({}-degree bins): {:?}\n",
        s.objects,
        s.completed,
        s.train.objects,
        s.train.grasps,
        100.0 * s.train.success_ratio,
        s.held_out.objects,
        s.held_out.grasps,
        100.0 * s.held_out.success_ratio,
        s.grasps_per_object.min,
        s.grasps_per_object.max,
        s.grasps_per_object.mean,
        s.views_per_object.min,
        s.views_per_object.max,
        s.by_stage,
        s.by_source,
        s.approach_bin_deg,
        s.approach_histogram,
    )
}

pub fn run(args: Args) -> Result<Report, CliError> {
    match args.command {
        Sub::Generate(a) => {
            let recipe = build_recipe(&a)?;
            let task = ProgressTask::new();
            let report = generate(&recipe, &a.out, &task).map_err(dataset_error)?;
            task.finish();
            let human = format!(
                "dataset in {}: {} objects ({} made now, {} already done, {} files left out) in {:.1} s\n{}",
                report.out_dir,
                report.objects,
                report.generated,
                report.skipped,
                report.excluded.len(),
                report.elapsed_s,
                stats_human(&report.stats)
            );
            Ok(Report {
                human,
                json: serde_json::to_value(&report).map_err(|e| CliError::Failed(e.into()))?,
            })
        }
        Sub::Stats { dir } => {
            let s = stats::of_folder(&dir).map_err(dataset_error)?;
            Ok(Report {
                human: stats_human(&s),
                json: serde_json::to_value(&s).map_err(|e| CliError::Failed(e.into()))?,
            })
        }
        Sub::ImportAcronym(a) => {
            let task = ProgressTask::new();
            let report = import_acronym(
                &a.files,
                a.meshes.as_deref(),
                &a.out,
                a.views,
                a.seed,
                &task,
            )
            .map_err(dataset_error)?;
            task.finish();
            let human = format!(
                "imported {} ACRONYM objects ({} grasps, {:.1}% successful) into {}\n",
                report.objects,
                report.grasps,
                100.0 * report.success_ratio,
                report.out_dir
            );
            Ok(Report {
                human,
                json: serde_json::to_value(&report).map_err(|e| CliError::Failed(e.into()))?,
            })
        }
    }
}
