//! `capgrasp bench`: the paper's simulation benchmark (section VI-A) on a dataset's
//! held-out objects. Parsing and formatting only; the work is
//! `capgrasp_methods::benchmark::run`.

use std::fmt::Write as _;
use std::path::PathBuf;

use super::progress::ProgressTask;
use capgrasp_methods::Registry;
use capgrasp_methods::benchmark::{
    self, BenchConfig, BenchError, CloudSource, DEFAULT_GRASPS_PER_SECTOR, ResultsDir, RunReport,
};
use capgrasp_methods::sectors::SECTOR_COUNT;

use super::{CliError, Report};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Dataset folder (with manifest.json); its held-out objects are benchmarked.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Use only the first N held-out objects.
    #[arg(long)]
    pub objects: Option<usize>,
    /// Methods, comma separated (default: every method available).
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Cone half-angles in degrees, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = [30.0, 45.0, 60.0, 75.0, 90.0])]
    pub alphas: Vec<f64>,
    /// Grasps per sector (the paper: 200). Fewer make a quicker, noisier run; the
    /// report states the number used.
    #[arg(long, default_value_t = DEFAULT_GRASPS_PER_SECTOR)]
    pub grasps_per_sector: usize,
    /// Only these sector indices, comma separated (default: all 32).
    #[arg(long, value_delimiter = ',')]
    pub sectors: Vec<usize>,
    /// Results folder; a run with the same settings resumes there
    /// [default: bench-results/<dataset>-k<grasps per sector>-seed<seed>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// What the samplers see: `view` (the first rendered view, the paper's setting) or
    /// `surface` (points over the whole mesh).
    #[arg(long, default_value = "view")]
    pub cloud: CloudSource,
    /// Weights folder of the CAPGrasp sampler (for the capgrasp-* methods).
    #[arg(long, env = "CAPGRASP_WEIGHTS")]
    pub weights: Option<PathBuf>,
}

fn to_cli(e: BenchError) -> CliError {
    if e.is_bad_input() {
        CliError::bad_input(e)
    } else {
        CliError::Failed(anyhow::Error::new(e))
    }
}

pub fn run(args: Args) -> Result<Report, CliError> {
    let registry = Registry::standard(args.weights.as_deref());
    let methods = if args.methods.is_empty() {
        registry.names().iter().map(|m| m.to_string()).collect()
    } else {
        args.methods.clone()
    };
    let config = BenchConfig {
        methods,
        alphas_deg: args.alphas.clone(),
        grasps_per_sector: args.grasps_per_sector,
        sectors: if args.sectors.is_empty() {
            (0..SECTOR_COUNT).collect()
        } else {
            args.sectors.clone()
        },
        seed: args.seed,
        ..BenchConfig::default()
    };
    config.validate().map_err(to_cli)?;
    if args.objects == Some(0) {
        return Err(CliError::bad_input("--objects must be at least 1"));
    }
    let out = args.out.clone().unwrap_or_else(|| {
        let name = args
            .dataset
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dataset".into());
        PathBuf::from("bench-results").join(format!(
            "{name}-k{}-seed{}",
            config.grasps_per_sector, config.seed
        ))
    });
    let objects =
        benchmark::load_held_out(&args.dataset, args.objects, args.cloud).map_err(to_cli)?;
    let results = ResultsDir::open(&out, &config.fingerprint()).map_err(to_cli)?;
    let task = ProgressTask::new();
    let report = benchmark::run(&objects, &registry, &config, &results, &task).map_err(to_cli)?;
    task.finish();
    Ok(Report {
        human: human(&report, &out),
        json: json(&report, &args, &out),
    })
}

fn json(r: &RunReport, args: &Args, out: &std::path::Path) -> serde_json::Value {
    serde_json::json!({
        "dataset": args.dataset.display().to_string(),
        "out": out.display().to_string(),
        "objects": r.objects,
        "grasps_per_sector": r.config.grasps_per_sector,
        "sectors": r.config.sectors.len(),
        "seed": r.config.seed,
        "cloud": args.cloud,
        "units_total": r.units_total,
        "units_run": r.units_run,
        "units_skipped": r.units_skipped,
        "grasps_evaluated": r.grasps_evaluated,
        "elapsed_s": r.elapsed_s,
        "results": r.summary.table.iter().map(|row| serde_json::json!({
            "method": row.method,
            "alpha": row.alpha_deg,
            "auc": row.auc,
            "kept_ratio": row.kept_ratio,
            "success_rate": row.success_rate,
            "grasps": row.grasps,
            "units": row.units,
            "ground_truth": row.ground_truth,
            "covered": row.covered,
            "sample_ms": row.sample_ms,
        })).collect::<Vec<_>>(),
        "per_object": r.summary.per_object,
        "curves": r.summary.curves,
    })
}

fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{:.2}%", v * 100.0))
}

fn num(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2}"))
}

fn mean(v: &[Option<f64>]) -> Option<f64> {
    let v: Vec<f64> = v.iter().flatten().copied().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn human(r: &RunReport, out: &std::path::Path) -> String {
    let c = &r.config;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} held-out objects, {} of {SECTOR_COUNT} sectors, {} grasps per sector{}, seed {}",
        r.objects.len(),
        c.sectors.len(),
        c.grasps_per_sector,
        if c.grasps_per_sector == DEFAULT_GRASPS_PER_SECTOR {
            ""
        } else {
            " (reduced; the paper uses 200)"
        },
        c.seed
    );
    let _ = writeln!(
        s,
        "{} units ({} run now, {} resumed), {} grasps simulated in {:.1} s; results in {}",
        r.units_total,
        r.units_run,
        r.units_skipped,
        r.grasps_evaluated,
        r.elapsed_s,
        out.display()
    );
    let cell = |method: &str, alpha: f64| {
        r.summary
            .table
            .iter()
            .find(|row| row.method == method && row.alpha_deg == alpha)
    };
    let _ = writeln!(s, "\nAUC / kept ratio (Table I)");
    let mut header = format!("{:<18}", "method");
    for a in &c.alphas_deg {
        let _ = write!(header, "{:>17}", format!("{a}"));
    }
    let _ = writeln!(s, "{header}{:>17}", "avg");
    for m in &c.methods {
        let mut line = format!("{m:<18}");
        let (mut aucs, mut kept) = (Vec::new(), Vec::new());
        for &a in &c.alphas_deg {
            let row = cell(m, a);
            let (auc, k) = (row.and_then(|r| r.auc), row.and_then(|r| r.kept_ratio));
            aucs.push(auc);
            kept.push(k);
            let _ = write!(line, "{:>17}", format!("{} / {}", num(auc), pct(k)));
        }
        let _ = writeln!(
            s,
            "{line}{:>17}",
            format!("{} / {}", num(mean(&aucs)), pct(mean(&kept)))
        );
    }
    let _ = writeln!(s, "\nsuccess rate (grasps)");
    let _ = writeln!(s, "{header}");
    for m in &c.methods {
        let mut line = format!("{m:<18}");
        for &a in &c.alphas_deg {
            let row = cell(m, a);
            let _ = write!(
                line,
                "{:>17}",
                format!(
                    "{} ({})",
                    pct(row.and_then(|r| r.success_rate)),
                    row.map_or(0, |r| r.grasps)
                )
            );
        }
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(
        s,
        "\nsuccessful / simulated grasps per object (Table II-like)"
    );
    let mut header = format!("{:<24}", "object");
    for m in &c.methods {
        let _ = write!(header, "{m:>16}");
    }
    let _ = writeln!(s, "{header}");
    for o in &r.objects {
        let mut line = format!("{o:<24}");
        for m in &c.methods {
            let row = r
                .summary
                .per_object
                .iter()
                .find(|row| &row.object == o && &row.method == m);
            let _ = write!(
                line,
                "{:>16}",
                row.map_or("-".into(), |r| format!("{}/{}", r.successes, r.grasps))
            );
        }
        let _ = writeln!(s, "{line}");
    }
    s
}
