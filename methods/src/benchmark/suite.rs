//! The generalisation suite: every method on objects of shape families that no network
//! was trained on (and on unseen seeds of the trained families), with both kinds of
//! cloud a user brings (a single depth view, a fused full-surface scan), in the cones
//! a user asks for. One table: success of all grasps, of each method's 10 best, kept
//! ratio, and how well each method's score ranks grasps inside one cone.
//!
//! Each (group, cloud) pair is an ordinary benchmark run ([`super::run`]) in its own
//! results folder, so the suite resumes after a cancel and stays deterministic per
//! seed; the table is built from the stored units.

use std::path::{Path, PathBuf};

use capgrasp_dataset::Family;
use capgrasp_dataset::format::ObjectEntry;
use capgrasp_dataset::objects::ObjectSpec;
use capgrasp_models::metrics::roc_auc;
use capgrasp_models::task::{Subtask, Task};
use serde::{Deserialize, Serialize};

use crate::registry::Registry;

use super::config::BenchConfig;
use super::error::BenchError;
use super::object::{CloudSource, ObjectPick, load_held_out_where};
use super::record::{ResultsDir, UnitRecord};
use super::runner::run;

/// The suite's cone half-angles, degrees (a narrow and a wide cone).
pub const SUITE_ALPHAS_DEG: [f64; 2] = [30.0, 60.0];
/// Sectors whose centres are the suite's cone axes: four spread over the sphere.
pub const SUITE_SECTORS: [usize; 4] = [4, 9, 22, 27];
/// Grasps asked of each method per cone.
pub const SUITE_GRASPS: usize = 200;

/// Which held-out objects a part of the suite covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuiteGroup {
    /// Objects of [`Family::HELD_OUT`]: shapes of kinds never trained on.
    HeldOutFamilies,
    /// Unseen seeds of the training families.
    SeenFamilies,
}

impl SuiteGroup {
    pub const ALL: [SuiteGroup; 2] = [SuiteGroup::HeldOutFamilies, SuiteGroup::SeenFamilies];

    pub fn name(self) -> &'static str {
        match self {
            SuiteGroup::HeldOutFamilies => "held_out_families",
            SuiteGroup::SeenFamilies => "seen_families",
        }
    }

    /// Whether a held-out dataset entry belongs to this group (only family objects do).
    pub fn contains(self, entry: &ObjectEntry) -> bool {
        match &entry.source {
            ObjectSpec::Family { family, .. } => {
                Family::HELD_OUT.contains(family) == (self == SuiteGroup::HeldOutFamilies)
            }
            _ => false,
        }
    }
}

/// What the suite runs; [`SuiteConfig::new`] fills the documented defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteConfig {
    /// Methods, grasps per cone, cones (alphas x sectors), seed and simulator.
    pub bench: BenchConfig,
    pub groups: Vec<SuiteGroup>,
    pub clouds: Vec<CloudSource>,
    /// At most this many objects per group (spread over the group), all when `None`.
    pub max_objects: Option<usize>,
}

impl SuiteConfig {
    pub fn new(methods: Vec<String>, seed: u64) -> Self {
        Self {
            bench: BenchConfig {
                methods,
                alphas_deg: SUITE_ALPHAS_DEG.to_vec(),
                grasps_per_sector: SUITE_GRASPS,
                sectors: SUITE_SECTORS.to_vec(),
                seed,
                ..BenchConfig::default()
            },
            groups: SuiteGroup::ALL.to_vec(),
            clouds: vec![CloudSource::View, CloudSource::Fused],
            max_objects: None,
        }
    }
}

/// One line of the suite's table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteRow {
    pub group: SuiteGroup,
    pub cloud: CloudSource,
    pub method: String,
    pub alpha_deg: f64,
    pub objects: usize,
    pub grasps: usize,
    /// Simulated success of every returned grasp; `None` when none was returned.
    pub success_rate: Option<f64>,
    /// Success of each cone's 10 best grasps by the method's own score.
    pub top10_success_rate: Option<f64>,
    pub kept_ratio: Option<f64>,
    /// Mean over cones (one object, one cone) of the ROC AUC of the method's score
    /// against simulated success; cones with one class only are left out.
    pub within_cone_auc: Option<f64>,
    /// The same over the grasps the physics stage decided (past collision checks).
    pub contact_auc: Option<f64>,
    pub sample_ms: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SuiteReport {
    pub config: SuiteConfig,
    pub rows: Vec<SuiteRow>,
    /// The objects of each (group, cloud) part, by name.
    pub objects: Vec<(SuiteGroup, CloudSource, Vec<String>)>,
    pub elapsed_s: f64,
}

/// Mean of the per-cone AUCs of the units' scores, over the grasps `keep` accepts.
fn mean_auc(units: &[&UnitRecord], keep: &dyn Fn(&super::GraspOutcome) -> bool) -> Option<f64> {
    let aucs: Vec<f64> = units
        .iter()
        .filter_map(|u| {
            let (scores, labels): (Vec<f32>, Vec<bool>) = u
                .outcomes
                .iter()
                .filter(|o| keep(o))
                .map(|o| (o.score, o.success))
                .unzip();
            roc_auc(&scores, &labels)
        })
        .collect();
    (!aucs.is_empty()).then(|| aucs.iter().sum::<f64>() / aucs.len() as f64)
}

/// The rows of one (group, cloud) part from its stored units: one per method and
/// alpha, also for a method that returned no grasp at all.
pub fn rows_for(
    group: SuiteGroup,
    cloud: CloudSource,
    config: &BenchConfig,
    objects: usize,
    records: &[UnitRecord],
) -> Vec<SuiteRow> {
    let summary = super::aggregate(records, &config.methods, &config.alphas_deg);
    let mut rows = Vec::new();
    for method in &config.methods {
        for &alpha in &config.alphas_deg {
            let units: Vec<&UnitRecord> = records
                .iter()
                .filter(|r| &r.method == method && r.alpha_deg == alpha)
                .collect();
            let agg = summary
                .table
                .iter()
                .find(|r| &r.method == method && r.alpha_deg == alpha);
            rows.push(SuiteRow {
                group,
                cloud,
                method: method.clone(),
                alpha_deg: alpha,
                objects,
                grasps: agg.map_or(0, |r| r.grasps),
                success_rate: agg.and_then(|r| r.success_rate),
                top10_success_rate: agg.and_then(|r| r.top_k_success_rate),
                kept_ratio: agg.and_then(|r| r.kept_ratio),
                within_cone_auc: mean_auc(&units, &|_| true),
                contact_auc: mean_auc(&units, &|o| o.physics_decided == Some(true)),
                sample_ms: agg.map_or(0.0, |r| r.sample_ms),
            });
        }
    }
    rows
}

/// The results folder of one part under the suite's root.
pub fn part_dir(root: &Path, group: SuiteGroup, cloud: CloudSource) -> PathBuf {
    let cloud = match cloud {
        CloudSource::View => "view",
        CloudSource::Surface => "surface",
        CloudSource::Fused => "fused",
    };
    root.join(format!("{}-{cloud}", group.name()))
}

/// Runs (or resumes) every part of the suite on `dataset`'s held-out family objects
/// and writes `suite.json` under `root`.
pub fn run_suite(
    dataset: &Path,
    registry: &Registry,
    config: &SuiteConfig,
    root: &Path,
    task: &dyn Task,
) -> Result<SuiteReport, BenchError> {
    let start = std::time::Instant::now();
    config.bench.validate()?;
    if config.groups.is_empty() || config.clouds.is_empty() {
        return Err(BenchError::BadInput(
            "the suite needs at least one group and one cloud kind".into(),
        ));
    }
    let parts: Vec<(SuiteGroup, CloudSource)> = config
        .groups
        .iter()
        .flat_map(|&g| config.clouds.iter().map(move |&c| (g, c)))
        .collect();
    let mut rows = Vec::new();
    let mut objects_seen = Vec::new();
    for (i, &(group, cloud)) in parts.iter().enumerate() {
        let objects = load_held_out_where(
            dataset,
            config.max_objects,
            ObjectPick::Spread,
            cloud,
            &|e| group.contains(e),
        )
        .map_err(|e| match e {
            BenchError::BadInput(m) => BenchError::BadInput(format!(
                "{} ({}): {m}; generate the dataset with `capgrasp dataset generate --preset generalisation`",
                group.name(),
                dataset.display()
            )),
            other => other,
        })?;
        let results = ResultsDir::open(&part_dir(root, group, cloud), &config.bench.fingerprint())?;
        let n = parts.len() as f64;
        let part_task = Subtask::new(task, i as f64 / n, (i + 1) as f64 / n);
        run(&objects, registry, &config.bench, &results, &part_task)?;
        let mut records = Vec::new();
        for o in &objects {
            records.extend(results.read_object(&o.name)?);
        }
        rows.extend(rows_for(
            group,
            cloud,
            &config.bench,
            objects.len(),
            &records,
        ));
        objects_seen.push((
            group,
            cloud,
            objects.iter().map(|o| o.name.clone()).collect(),
        ));
    }
    let report = SuiteReport {
        config: config.clone(),
        rows,
        objects: objects_seen,
        elapsed_s: start.elapsed().as_secs_f64(),
    };
    std::fs::create_dir_all(root).map_err(|e| BenchError::io(root, e))?;
    let path = root.join("suite.json");
    let text = serde_json::to_string_pretty(&report).expect("the report serialises");
    std::fs::write(&path, text).map_err(|e| BenchError::io(&path, e))?;
    Ok(report)
}

impl SuiteReport {
    /// The suite's one table, as Markdown (docs/benchmark.md prints it as is).
    pub fn markdown_table(&self) -> String {
        let pct = |v: Option<f64>| v.map_or("-".into(), |v| format!("{:.1}%", 100.0 * v));
        let num = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3}"));
        let cloud = |c: CloudSource| match c {
            CloudSource::View => "depth view",
            CloudSource::Surface => "mesh surface",
            CloudSource::Fused => "fused scan",
        };
        let mut s = String::from(
            "| objects | cloud | method | alpha | success (all) | top-10 success | kept | within-cone AUC | contact AUC | grasps |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.rows {
            s.push_str(&format!(
                "| {} ({}) | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.group.name().replace('_', " "),
                r.objects,
                cloud(r.cloud),
                r.method,
                r.alpha_deg,
                pct(r.success_rate),
                pct(r.top10_success_rate),
                pct(r.kept_ratio),
                num(r.within_cone_auc),
                num(r.contact_auc),
                r.grasps
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::record::GraspOutcome;

    fn unit(method: &str, alpha: f64, outs: &[(f32, bool)]) -> UnitRecord {
        let outcomes: Vec<GraspOutcome> = outs
            .iter()
            .map(|&(score, success)| GraspOutcome {
                score,
                success,
                in_cone: true,
                covers: Vec::new(),
                physics_decided: Some(true),
            })
            .collect();
        let successes = outcomes.iter().filter(|o| o.success).count();
        UnitRecord {
            object: "o".into(),
            method: method.into(),
            alpha_deg: alpha,
            sector: 4,
            seed: 0,
            requested: 200,
            grasps: outcomes.len(),
            successes,
            ground_truth: 0,
            covered: 0,
            kept_ratio: Some(1.0),
            success_rate: (!outcomes.is_empty()).then(|| successes as f64 / outcomes.len() as f64),
            auc: None,
            sample_ms: 1.0,
            eval_ms: 1.0,
            verdicts: Default::default(),
            spread: None,
            outcomes,
        }
    }

    #[test]
    fn every_method_gets_a_row_even_when_it_returned_no_grasp() {
        let config = SuiteConfig::new(vec!["good".into(), "empty".into()], 0).bench;
        let records = vec![
            unit("good", 30.0, &[(0.9, true), (0.8, true), (0.1, false)]),
            unit("good", 60.0, &[(0.9, true), (0.2, false)]),
            unit("empty", 30.0, &[]),
            unit("empty", 60.0, &[]),
        ];
        let rows = rows_for(
            SuiteGroup::HeldOutFamilies,
            CloudSource::Fused,
            &config,
            1,
            &records,
        );
        assert_eq!(rows.len(), 4);
        let empty: Vec<_> = rows.iter().filter(|r| r.method == "empty").collect();
        assert_eq!(empty.len(), 2);
        assert!(
            empty
                .iter()
                .all(|r| r.grasps == 0 && r.success_rate.is_none())
        );
        let good = rows
            .iter()
            .find(|r| r.method == "good" && r.alpha_deg == 30.0)
            .unwrap();
        assert_eq!(good.within_cone_auc, Some(1.0));
        assert!((good.success_rate.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        let report = SuiteReport {
            config: SuiteConfig::new(vec!["good".into(), "empty".into()], 0),
            rows,
            objects: Vec::new(),
            elapsed_s: 0.0,
        };
        let table = report.markdown_table();
        assert_eq!(table.lines().count(), 2 + 4, "{table}");
        assert!(table.contains("| empty | 30 | - | - |"), "{table}");
    }

    #[test]
    fn a_score_that_inverts_success_has_auc_zero() {
        let records = vec![unit("m", 30.0, &[(0.1, true), (0.9, false)])];
        let config = SuiteConfig::new(vec!["m".into()], 0).bench;
        let rows = rows_for(
            SuiteGroup::SeenFamilies,
            CloudSource::View,
            &config,
            1,
            &records,
        );
        assert_eq!(rows[0].within_cone_auc, Some(0.0));
        assert_eq!(rows[1].grasps, 0, "alpha 60 has no unit");
    }
}
