//! `benchmark`: the paper's simulation benchmark (section VI-A) as a queued job. It
//! calls the same runner as `capgrasp bench` (`capgrasp_methods::benchmark::run`) on
//! the held-out objects of a dataset of the job's project, keeps its results in
//! `<data_dir>/benchmarks/<job id>/` (so a retry after a crash resumes where the last
//! attempt stopped), and registers the run in the dashboards' tables in the job's
//! completion transaction. A cancelled run registers nothing; its finished units stay
//! in the folder.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use capgrasp_methods::benchmark::{
    self, BenchConfig, BenchError, BenchRequest, CloudSource, DEFAULT_ALPHAS_DEG,
    DEFAULT_GRASPS_PER_SECTOR, ObjectPick, ResultsDir,
};
use capgrasp_methods::registry::Registry as Methods;
use capgrasp_models::task::Task;
use capgrasp_sim::Stage;
use capgrasp_store::dashboards::{self, NewBenchmarkRun};

use super::dataset::{check_name, datasets_dir};
use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind};
use crate::record::JobId;

/// Where benchmark jobs keep their results (`<data_dir>/benchmarks/<job id>`).
pub const BENCHMARKS_DIR: &str = "benchmarks";
/// The most characters of a run's name.
const MAX_NAME: usize = 200;

pub struct Benchmark {
    data_dir: PathBuf,
    methods: Arc<Methods>,
}

impl Benchmark {
    /// Datasets are read from the job's project's `datasets` folder
    /// ([`super::dataset::project_dir`]), results kept in `<data_dir>/benchmarks/`.
    pub fn new(data_dir: impl Into<PathBuf>, methods: Arc<Methods>) -> Self {
        Self {
            data_dir: data_dir.into(),
            methods,
        }
    }

    /// The data folder of a server whose blob store is `blobs` (`<data_dir>/blobs`).
    pub fn for_blobs(blobs: &capgrasp_store::BlobStore, methods: Arc<Methods>) -> Self {
        let root = blobs.root();
        Self::new(root.parent().unwrap_or(root), methods)
    }

    /// The dataset `name` of a job in `project`, for a valid name (no path separators,
    /// no `..`).
    pub fn dataset_dir(&self, project: Option<&str>, name: &str) -> Result<PathBuf, String> {
        check_dataset_name(name)?;
        Ok(datasets_dir(&self.data_dir, project)?.join(name))
    }

    /// `<data_dir>/benchmarks/<job id>`.
    pub fn results_dir(&self, job: JobId) -> PathBuf {
        self.data_dir.join(BENCHMARKS_DIR).join(job.to_string())
    }

    /// The datasets of `project` (a folder with a `manifest.json`), sorted.
    pub fn available_datasets(&self, project: Option<&str>) -> Vec<String> {
        let Ok(dir) = datasets_dir(&self.data_dir, project) else {
            return Vec::new();
        };
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok())
            .filter(|e| e.path().join("manifest.json").is_file())
            .filter_map(|e| e.file_name().into_string().ok())
            .filter(|n| check_dataset_name(n).is_ok())
            .collect();
        names.sort();
        names
    }
}

/// Dataset names are `[a-z0-9_-]{1,64}`, so a payload can never point outside its
/// project's datasets folder.
pub fn check_dataset_name(name: &str) -> Result<(), String> {
    check_name("dataset name", name)
}

fn default_alphas() -> Vec<f64> {
    DEFAULT_ALPHAS_DEG.to_vec()
}

fn default_grasps_per_sector() -> usize {
    DEFAULT_GRASPS_PER_SECTOR
}

/// The benchmark's settings, as `capgrasp bench` takes them (the dataset by name).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchmarkPayload {
    /// A dataset of the job's project; its held-out objects are used.
    pub dataset: String,
    /// Only N held-out objects (default: all), chosen by `pick`.
    #[serde(default)]
    pub objects: Option<usize>,
    /// `first` (default): the first N in manifest order; `spread`: N evenly spread.
    #[serde(default)]
    pub pick: ObjectPick,
    /// Method names (default: every available method).
    #[serde(default)]
    pub methods: Vec<String>,
    /// Cone half-angles, degrees (default: 30, 45, 60, 75, 90).
    #[serde(default = "default_alphas")]
    pub alphas: Vec<f64>,
    /// Grasps each method samples per sector (the paper: 200; fewer is a reduced run).
    #[serde(default = "default_grasps_per_sector")]
    pub grasps_per_sector: usize,
    /// Sector indices (default: all 32).
    #[serde(default)]
    pub sectors: Vec<usize>,
    /// What the samplers see: `view` (the first rendered view) or `surface`.
    #[serde(default)]
    pub cloud: CloudSource,
    #[serde(default)]
    pub seed: u64,
    /// Simulator stages (`analytic`, `physics`, `both`; default `both`).
    #[serde(default)]
    pub stage: Option<Stage>,
    /// The run's name on the dashboards (default: dataset, methods and settings).
    #[serde(default)]
    pub name: Option<String>,
}

impl BenchmarkPayload {
    /// The runner's configuration (methods defaulting to every available one).
    pub fn config(&self, methods: &Methods) -> BenchConfig {
        BenchConfig::from_request(
            BenchRequest {
                methods: self.methods.clone(),
                alphas_deg: self.alphas.clone(),
                grasps_per_sector: self.grasps_per_sector,
                sectors: self.sectors.clone(),
                seed: self.seed,
                stage: self.stage,
            },
            &methods.names(),
        )
    }

    fn run_name(&self, config: &BenchConfig) -> String {
        match self.name.as_deref().map(str::trim) {
            Some(n) if !n.is_empty() => n.to_string(),
            _ => format!(
                "{} {} k{} seed{}",
                self.dataset,
                config.methods.join(","),
                config.grasps_per_sector,
                config.seed
            ),
        }
    }
}

/// What a finished run hands to the commit step.
pub struct BenchmarkOutput {
    run: NewBenchmarkRun,
    results_dir: PathBuf,
    units_total: usize,
    units_run: usize,
    units_skipped: usize,
    table: Value,
}

fn bench_failure(e: BenchError) -> JobFailure {
    match e {
        BenchError::Cancelled(_) => JobFailure::Cancelled,
        // A disk hiccup may pass; the finished units are kept for the retry.
        BenchError::Io { .. } => JobFailure::retryable(e),
        other => JobFailure::permanent(other),
    }
}

impl JobKind for Benchmark {
    type Payload = BenchmarkPayload;
    type Output = BenchmarkOutput;

    fn name(&self) -> &'static str {
        "benchmark"
    }

    /// A run takes both cores for a long time: one at a time.
    fn concurrency_limit(&self) -> Option<u32> {
        Some(1)
    }

    fn heavy(&self) -> bool {
        true
    }

    fn validate(&self, p: &BenchmarkPayload, project: Option<&str>) -> Result<(), String> {
        let dir = self.dataset_dir(project, &p.dataset)?;
        if !dir.join("manifest.json").is_file() {
            let available = self.available_datasets(project);
            return Err(format!(
                "unknown dataset {:?}; available: {}",
                p.dataset,
                if available.is_empty() {
                    "none (generate one first)".to_string()
                } else {
                    available.join(", ")
                }
            ));
        }
        for m in &p.methods {
            self.methods.get(m).map_err(|e| e.to_string())?;
        }
        if p.objects == Some(0) {
            return Err("objects must be at least 1".into());
        }
        if p.name.as_ref().is_some_and(|n| n.trim().len() > MAX_NAME) {
            return Err(format!("name must be at most {MAX_NAME} characters"));
        }
        let config = p.config(&self.methods);
        if config.methods.is_empty() {
            return Err("no method is available to benchmark".into());
        }
        config.validate().map_err(|e| e.to_string())
    }

    fn run(&self, p: BenchmarkPayload, ctx: &JobContext) -> Result<BenchmarkOutput, JobFailure> {
        ctx.checkpoint(0.0, "loading the held-out objects")?;
        let dataset = self
            .dataset_dir(ctx.project_id(), &p.dataset)
            .map_err(JobFailure::permanent)?;
        let config = p.config(&self.methods);
        let objects = benchmark::load_held_out(&dataset, p.objects, p.pick, p.cloud)
            .map_err(bench_failure)?;
        let out = self.results_dir(ctx.job_id());
        let results = ResultsDir::open(&out, &config.fingerprint()).map_err(bench_failure)?;
        let report = benchmark::run(&objects, &self.methods, &config, &results, ctx)
            .map_err(bench_failure)?;
        // Read back through the same function `capgrasp bench import` uses, so a job's
        // run and an imported folder register identically. The project is the job's.
        let mut run = dashboards::run_from_results_folder(&out, 0, &p.run_name(&config))?;
        if run.metrics.is_empty() {
            return Err(JobFailure::permanent(format!(
                "no held-out object has successful ground-truth grasps in the chosen sectors, \
                 so there is no AUC to register (the units are kept in {})",
                out.display()
            )));
        }
        if let Value::Object(c) = &mut run.config {
            c.insert("dataset".into(), json!(p.dataset));
            c.insert("cloud".into(), json!(p.cloud));
            c.insert("objects_requested".into(), json!(p.objects));
            c.insert("pick".into(), json!(p.pick));
            // Which weights each learned method ran (the runs page shows it).
            let weights: serde_json::Map<String, Value> = config
                .methods
                .iter()
                .filter_map(|m| {
                    let w = self.methods.get(m).ok()?.weights()?;
                    Some((m.clone(), json!(w)))
                })
                .collect();
            if !weights.is_empty() {
                c.insert("weights".into(), Value::Object(weights));
            }
        }
        Ok(BenchmarkOutput {
            run,
            results_dir: out,
            units_total: report.units_total,
            units_run: report.units_run,
            units_skipped: report.units_skipped,
            table: serde_json::to_value(&report.summary.table).unwrap_or(Value::Null),
        })
    }

    async fn commit(
        &self,
        out: BenchmarkOutput,
        cx: &mut CommitContext<'_>,
    ) -> Result<Value, JobFailure> {
        let mut run = out.run;
        let project_id = cx.project_id.and_then(|p| p.parse::<i64>().ok());
        let registered = match project_id {
            Some(project_id) => {
                run.project_id = project_id;
                run.job_id = Some(cx.job_id.to_string());
                run.partial |= cx.partial;
                let created_by = cx.created_by.and_then(|u| u.parse().ok());
                Some(dashboards::register_benchmark_run_in(cx.conn, &run, created_by).await?)
            }
            // Jobs outside projects (worker tooling) keep only their results folder.
            None => None,
        };
        Ok(json!({
            "benchmark_run_id": registered,
            "dashboard": registered.map(|id| format!("/dash/methods?run={id}")),
            "results_dir": display(&out.results_dir),
            "units_total": out.units_total,
            "units_run": out.units_run,
            "units_skipped": out.units_skipped,
            "table": out.table,
        }))
    }
}

fn display(p: &Path) -> String {
    p.display().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dataset_names_cannot_leave_the_datasets_folder() {
        for bad in ["", "..", "a/b", "../x", "A", "x y", "a.b", &"a".repeat(65)] {
            assert!(check_dataset_name(bad).is_err(), "{bad:?} accepted");
        }
        for good in ["default", "tiny-2", "set_01", &"a".repeat(64)] {
            check_dataset_name(good).unwrap();
        }
    }

    #[test]
    fn payload_defaults_are_the_papers_protocol() {
        let p: BenchmarkPayload = serde_json::from_value(json!({"dataset": "d"})).unwrap();
        let c = p.config(&Methods::standard(None));
        assert_eq!(c.alphas_deg, DEFAULT_ALPHAS_DEG.to_vec());
        assert_eq!(c.grasps_per_sector, 200);
        assert_eq!(c.sectors.len(), capgrasp_methods::sectors::SECTOR_COUNT);
        assert_eq!(c.methods, vec!["antipodal".to_string()]);
        assert!(
            serde_json::from_value::<BenchmarkPayload>(json!({"dataset": "d", "typo": 1})).is_err()
        );
    }
}
