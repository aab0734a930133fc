//! `capgrasp evaluate --object MESH --grasps FILE`: simulated evaluation of grasps
//! (analytic stage, physics stage or both), with agreement when the file has labels.

use std::path::PathBuf;
use std::time::Instant;

use capgrasp_models::task::Silent;
use capgrasp_scan::{ReadOptions, read_path};
use capgrasp_sim::agreement::StageAgreement;
use capgrasp_sim::evaluate::try_evaluate;
use capgrasp_sim::{EvalConfig, ObjectMesh, Stage, grasp_file};

use super::{CliError, Report};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The object mesh (OBJ, STL, PLY); grasps are poses in its frame.
    #[arg(long)]
    pub object: PathBuf,
    /// Metres per mesh unit (default: the grasp file's, e.g. ACRONYM's, else 1).
    #[arg(long)]
    pub scale: Option<f64>,
    /// Grasps: JSON (list of {"q":[w,x,y,z],"p":[x,y,z]} or 4x4 matrices), NPZ, or ACRONYM .h5.
    #[arg(long)]
    pub grasps: PathBuf,
    /// Which stages judge the grasps: analytic, physics or both (default: the
    /// config's, `both`).
    #[arg(long)]
    pub stage: Option<Stage>,
    /// An evaluation config (JSON of capgrasp_sim::EvalConfig; missing fields take defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write every grasp's outcome to this JSON file.
    #[arg(long)]
    pub outcomes: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<Report, CliError> {
    let mut config: EvalConfig = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| {
                CliError::bad_input(format!("cannot read config {}: {e}", p.display()))
            })?;
            serde_json::from_str(&text)
                .map_err(|e| CliError::bad_input(format!("invalid config {}: {e}", p.display())))?
        }
        None => EvalConfig::default(),
    };
    if let Some(stage) = args.stage {
        config.stage = stage;
    }
    let file = grasp_file::read(&args.grasps).map_err(CliError::bad_input)?;
    let scale = args.scale.or(file.scale).unwrap_or(1.0);
    let scan = read_path(&args.object, &ReadOptions::with_scale(scale)).map_err(|e| {
        CliError::bad_input(format!("cannot read object {}: {e}", args.object.display()))
    })?;
    let mesh = ObjectMesh::from_scan(&scan).map_err(CliError::bad_input)?;
    let start = Instant::now();
    let outcomes =
        try_evaluate(&mesh, None, &file.grasps, &config, &Silent).map_err(CliError::bad_input)?;
    let elapsed = start.elapsed().as_secs_f64();
    let successes = outcomes.iter().filter(|o| o.success).count();
    let collisions = outcomes.iter().filter(|o| o.collided()).count();
    let agreement = match &file.labels {
        Some(labels) => Some(StageAgreement::new(&outcomes, labels).map_err(CliError::bad_input)?),
        None => None,
    };
    if let Some(p) = &args.outcomes {
        let text = serde_json::to_string(&outcomes).map_err(|e| CliError::Failed(e.into()))?;
        std::fs::write(p, text)
            .map_err(|e| CliError::bad_input(format!("cannot write {}: {e}", p.display())))?;
    }
    let stage = serde_json::to_value(config.stage).unwrap_or_default();
    let n = outcomes.len();
    let mut human = format!(
        "{n} grasps on {} ({} triangles, scale {scale}), stage {}\n\
         successes {successes} ({:.1}%), collisions {collisions}, {elapsed:.2} s ({:.0} grasps/s)\n",
        args.object.display(),
        mesh.triangles().len(),
        stage.as_str().unwrap_or("both"),
        100.0 * successes as f64 / n.max(1) as f64,
        n as f64 / elapsed.max(1e-9),
    );
    let mut json = serde_json::json!({
        "grasps": n,
        "successes": successes,
        "collisions": collisions,
        "elapsed_s": elapsed,
        "stage": stage,
        "scale": scale,
    });
    if let Some(a) = &agreement {
        let c = &a.combined;
        human.push_str(&format!(
            "agreement with the file's labels: accuracy {:.3}, precision {:.3}, recall {:.3} \
             (TP {} FP {} TN {} FN {})\n",
            c.accuracy,
            c.precision,
            c.recall,
            c.confusion.true_positive,
            c.confusion.false_positive,
            c.confusion.true_negative,
            c.confusion.false_negative,
        ));
        json["agreement"] = serde_json::json!({
            "accuracy": c.accuracy,
            "precision": c.precision,
            "recall": c.recall,
            "confusion": c.confusion,
            "stages": a,
        });
    }
    Ok(Report { human, json })
}
