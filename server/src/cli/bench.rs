//! `capgrasp bench`: the paper's simulation benchmark (section VI-A) on a dataset's
//! held-out objects, and `capgrasp bench import` to register a results folder into a
//! server database for the dashboards. Parsing and formatting only; the work is
//! `capgrasp_methods::benchmark::run` and `capgrasp_store::dashboards`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::progress::ProgressTask;
use capgrasp_methods::Registry;
use capgrasp_methods::benchmark::{
    self, BenchConfig, BenchError, BenchRequest, CloudSource, DEFAULT_GRASPS_PER_SECTOR,
    ObjectPick, ResultsDir, RunReport, SuiteConfig, run_suite,
};
use capgrasp_methods::sectors::SECTOR_COUNT;
use capgrasp_sim::Stage;
use capgrasp_store::{Scope, StoreError, dashboards, projects, users};

use super::{CliError, Report};

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    pub action: Option<Action>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(clap::Subcommand, Debug)]
pub enum Action {
    /// Register an existing results folder (summary.json + objects/*.jsonl) into a
    /// server database, so the dashboards and the API show it.
    Import(ImportArgs),
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Dataset folder (with manifest.json); its held-out objects are benchmarked.
    #[arg(long, required = true)]
    pub dataset: Option<PathBuf>,
    /// Use only N held-out objects (chosen by --pick).
    #[arg(long)]
    pub objects: Option<usize>,
    /// Which N objects: `first` (manifest order) or `spread` (evenly over the list,
    /// mixing procedural objects and meshes).
    #[arg(long, default_value = "first")]
    pub pick: ObjectPick,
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
    /// Simulator stages each generated grasp goes through: `analytic`, `physics` or
    /// `both` (the default: the analytic stage, then physics for what it keeps).
    #[arg(long)]
    pub stage: Option<Stage>,
    /// What the samplers see: `view` (the first rendered view, the paper's setting) or
    /// `surface` (points over the whole mesh).
    #[arg(long, default_value = "view")]
    pub cloud: CloudSource,
    /// Weights folder of the learned methods (default: $CAPGRASP_WEIGHTS, else the
    /// shipped weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Run a named suite instead of the sector protocol: `generalisation` (held-out
    /// shape families and unseen seeds, depth views and fused scans, alpha 30 and 60,
    /// 200 grasps per cone; docs/benchmark.md). --objects caps the objects per group;
    /// --methods, --seed, --stage, --grasps-per-sector and --out apply.
    #[arg(long, value_parser = ["generalisation"])]
    pub suite: Option<String>,
}

#[derive(clap::Args, Debug)]
pub struct ImportArgs {
    /// The results folder `capgrasp bench` (or a benchmark job) wrote.
    pub results_dir: PathBuf,
    /// The run's name on the dashboards [default: the folder's name].
    #[arg(long)]
    pub name: Option<String>,
    /// Project id or name [default: the only project, when there is one].
    #[arg(long)]
    pub project: Option<String>,
    /// Who registers it (a username; default: nobody).
    #[arg(long)]
    pub user: Option<String>,
    /// The server's data folder holding the database.
    #[arg(long, default_value = "./data", env = "CAPGRASP_DATA_DIR")]
    pub data_dir: PathBuf,
    /// Database URL (default: sqlite://<data-dir>/capgrasp.db).
    #[arg(long = "database", env = "CAPGRASP_DATABASE_URL")]
    pub database: Option<String>,
}

fn to_cli(e: BenchError) -> CliError {
    if e.is_bad_input() {
        CliError::bad_input(e)
    } else {
        CliError::Failed(anyhow::Error::new(e))
    }
}

pub fn run(args: Args) -> Result<Report, CliError> {
    match args.action {
        Some(Action::Import(import_args)) => import(import_args),
        None => run_benchmark(args.run),
    }
}

fn run_benchmark(args: RunArgs) -> Result<Report, CliError> {
    let dataset = args
        .dataset
        .clone()
        .ok_or_else(|| CliError::bad_input("--dataset is required"))?;
    let weights = args
        .weights
        .clone()
        .unwrap_or_else(capgrasp_models::weights::default_weights_dir);
    let registry = Registry::standard(Some(&weights));
    if args.suite.is_some() {
        return run_generalisation_suite(&args, &dataset, &registry);
    }
    let config = BenchConfig::from_request(
        BenchRequest {
            methods: args.methods.clone(),
            alphas_deg: args.alphas.clone(),
            grasps_per_sector: args.grasps_per_sector,
            sectors: args.sectors.clone(),
            seed: args.seed,
            stage: args.stage,
        },
        &registry.names(),
    );
    config.validate().map_err(to_cli)?;
    if args.objects == Some(0) {
        return Err(CliError::bad_input("--objects must be at least 1"));
    }
    let out = args.out.clone().unwrap_or_else(|| {
        let name = dataset
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dataset".into());
        PathBuf::from("bench-results").join(format!(
            "{name}-k{}-seed{}",
            config.grasps_per_sector, config.seed
        ))
    });
    let objects =
        benchmark::load_held_out(&dataset, args.objects, args.pick, args.cloud).map_err(to_cli)?;
    let results = ResultsDir::open(&out, &config.fingerprint()).map_err(to_cli)?;
    let task = ProgressTask::new();
    let report = benchmark::run(&objects, &registry, &config, &results, &task).map_err(to_cli)?;
    task.finish();
    Ok(Report {
        human: human(&report, &out),
        json: json(&report, &args, &out),
    })
}

fn run_generalisation_suite(
    args: &RunArgs,
    dataset: &Path,
    registry: &Registry,
) -> Result<Report, CliError> {
    let methods = if args.methods.is_empty() {
        registry.names().iter().map(|m| m.to_string()).collect()
    } else {
        args.methods.clone()
    };
    let mut config = SuiteConfig::new(methods, args.seed);
    if args.grasps_per_sector != DEFAULT_GRASPS_PER_SECTOR {
        config.bench.grasps_per_sector = args.grasps_per_sector;
    }
    if let Some(stage) = args.stage {
        config.bench.eval.stage = stage;
    }
    if args.objects == Some(0) {
        return Err(CliError::bad_input("--objects must be at least 1"));
    }
    config.max_objects = args.objects;
    let out = args.out.clone().unwrap_or_else(|| {
        let name = dataset
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dataset".into());
        PathBuf::from("bench-results").join(format!(
            "{name}-generalisation-k{}-seed{}",
            config.bench.grasps_per_sector, config.bench.seed
        ))
    });
    let task = ProgressTask::new();
    let report = run_suite(dataset, registry, &config, &out, &task).map_err(to_cli)?;
    task.finish();
    let human = format!(
        "generalisation suite: {} grasps per cone, alphas {:?}, sectors {:?}, seed {}; {:.1} s; results in {}\n\n{}",
        config.bench.grasps_per_sector,
        config.bench.alphas_deg,
        config.bench.sectors,
        config.bench.seed,
        report.elapsed_s,
        out.display(),
        report.markdown_table()
    );
    let mut json = serde_json::to_value(&report).map_err(|e| CliError::Failed(e.into()))?;
    json["out"] = serde_json::json!(out.display().to_string());
    Ok(Report { human, json })
}

fn json(r: &RunReport, args: &RunArgs, out: &std::path::Path) -> serde_json::Value {
    serde_json::json!({
        "dataset": args.dataset.as_deref().map(|d| d.display().to_string()),
        "out": out.display().to_string(),
        "objects": r.objects,
        "grasps_per_sector": r.config.grasps_per_sector,
        "sectors": r.config.sectors.len(),
        "seed": r.config.seed,
        "cloud": args.cloud,
        "pick": args.pick,
        "stage": r.config.eval.stage,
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
            "top10_success_rate": row.top_k_success_rate,
            "spread": row.spread,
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
    let _ = writeln!(s, "\nsuccess rate of each unit's 10 best-scored grasps");
    let _ = writeln!(s, "{header}");
    for m in &c.methods {
        let mut line = format!("{m:<18}");
        for &a in &c.alphas_deg {
            let _ = write!(
                line,
                "{:>17}",
                pct(cell(m, a).and_then(|r| r.top_k_success_rate))
            );
        }
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(
        s,
        "\nspread of each unit's grasps: RMS distance of their centres (cm) / mean angle to their mean approach (deg)"
    );
    let _ = writeln!(s, "{header}");
    for m in &c.methods {
        let mut line = format!("{m:<18}");
        for &a in &c.alphas_deg {
            let cellv = cell(m, a)
                .and_then(|r| r.spread)
                .map(|sp| format!("{:.1} / {:.1}", 100.0 * sp.position_m, sp.approach_deg))
                .unwrap_or_else(|| "-".into());
            let _ = write!(line, "{cellv:>17}");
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

fn store_error(e: StoreError) -> CliError {
    match e {
        StoreError::Invalid(_) | StoreError::NotFound(_) | StoreError::Io(_) => {
            CliError::bad_input(e)
        }
        other => CliError::Failed(anyhow::Error::new(other)),
    }
}

/// `capgrasp bench import`: read the folder with the same function a benchmark job
/// uses and register it with `dashboards::register_benchmark_run` (as `POST
/// /dash/benchmark-runs` does).
fn import(args: ImportArgs) -> Result<Report, CliError> {
    let dir = args.results_dir.clone();
    if !dir.join("summary.json").is_file() {
        return Err(CliError::bad_input(format!(
            "{} is not a benchmark results folder (no summary.json); \
             run `capgrasp bench --out {}` first",
            dir.display(),
            dir.display()
        )));
    }
    let name = match args.name.as_deref().map(str::trim) {
        Some(n) if !n.is_empty() => n.to_string(),
        _ => dir
            .canonicalize()
            .ok()
            .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "imported benchmark".into()),
    };
    let url = match &args.database {
        Some(url) => url.clone(),
        None => {
            let file = args.data_dir.join("capgrasp.db");
            if !file.is_file() {
                return Err(CliError::bad_input(format!(
                    "no database at {}: give --data-dir or --database of a server \
                     (it is created by the first `capgrasp serve`)",
                    file.display()
                )));
            }
            format!("sqlite://{}", file.display())
        }
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failed(e.into()))?;
    runtime.block_on(async move {
        let db = capgrasp_store::connect(&url)
            .await
            .map_err(|e| CliError::Failed(anyhow::anyhow!("cannot open {url}: {e}")))?;
        let result = register(&db, &args, &name).await;
        db.close().await;
        let (id, project, run) = result?;
        Ok(import_report(id, &project, &run, &args.results_dir))
    })
}

async fn register(
    db: &capgrasp_store::Db,
    args: &ImportArgs,
    name: &str,
) -> Result<(i64, projects::Project, dashboards::NewBenchmarkRun), CliError> {
    let project = resolve_project(db, args.project.as_deref()).await?;
    let user = match &args.user {
        Some(u) => Some(
            users::find_user(db, u)
                .await
                .map_err(store_error)?
                .ok_or_else(|| CliError::bad_input(format!("no user named {u:?}")))?
                .id,
        ),
        None => None,
    };
    let run = dashboards::run_from_results_folder(&args.results_dir, project.id, name)
        .map_err(store_error)?;
    let id = dashboards::register_benchmark_run(db, &run, user)
        .await
        .map_err(store_error)?;
    Ok((id, project, run))
}

/// A project by id or name; without one, the only project there is.
async fn resolve_project(
    db: &capgrasp_store::Db,
    reference: Option<&str>,
) -> Result<projects::Project, CliError> {
    let all = dashboards::visible_projects(
        db,
        Scope {
            user_id: 0,
            all_projects: true,
        },
    )
    .await
    .map_err(store_error)?;
    let names = || {
        all.iter()
            .map(|(id, n)| format!("{n} ({id})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let found = match reference.map(str::trim) {
        Some(r) => all
            .iter()
            .find(|(id, n)| n == r || r.parse::<i64>().ok() == Some(*id))
            .ok_or_else(|| {
                CliError::bad_input(format!("no project {r:?}; projects: {}", names()))
            })?,
        None => match all.as_slice() {
            [only] => only,
            [] => return Err(CliError::bad_input("the database has no project yet")),
            _ => {
                return Err(CliError::bad_input(format!(
                    "name the project with --project: {}",
                    names()
                )));
            }
        },
    };
    projects::get_project(db, found.0)
        .await
        .map_err(store_error)
}

fn import_report(
    id: i64,
    project: &projects::Project,
    run: &dashboards::NewBenchmarkRun,
    dir: &Path,
) -> Report {
    let methods: std::collections::BTreeSet<&str> =
        run.metrics.iter().map(|m| m.method.as_str()).collect();
    let objects: std::collections::BTreeSet<&str> =
        run.results.iter().map(|r| r.object.as_str()).collect();
    let mut human = format!(
        "registered benchmark run {id} {:?} in project {} ({} methods, {} objects, {} metric rows, {} sector rows{})\n",
        run.name,
        project.name,
        methods.len(),
        objects.len(),
        run.metrics.len(),
        run.results.len(),
        if run.partial { ", partial" } else { "" }
    );
    for m in &run.metrics {
        let _ = writeln!(
            human,
            "  {:<18} alpha {:>5}  AUC {:.3}  kept {:.2}%  success {:.2}%  ({} grasps)",
            m.method,
            m.alpha_deg,
            m.auc,
            m.kept_ratio * 100.0,
            m.success_rate * 100.0,
            m.grasps
        );
    }
    let _ = writeln!(
        human,
        "dashboard: /dash/methods?run={id}   CSV: /api/v1/benchmark-runs/{id}/export.csv"
    );
    Report {
        human,
        json: serde_json::json!({
            "benchmark_run_id": id,
            "name": run.name,
            "project_id": project.id,
            "project": project.name,
            "results_dir": dir.display().to_string(),
            "partial": run.partial,
            "metrics": run.metrics.iter().map(|m| serde_json::json!({
                "method": m.method, "alpha": m.alpha_deg, "auc": m.auc,
                "kept_ratio": m.kept_ratio, "success_rate": m.success_rate, "grasps": m.grasps,
            })).collect::<Vec<_>>(),
            "results": run.results.len(),
            "dashboard": format!("/dash/methods?run={id}"),
            "export_csv": format!("/api/v1/benchmark-runs/{id}/export.csv"),
        }),
    }
}
