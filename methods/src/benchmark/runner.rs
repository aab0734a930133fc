//! Runs the units of a benchmark that are not stored yet, in parallel, and stores them.

use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use capgrasp_models::Cone;
use capgrasp_models::task::{Cancelled, Task};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

use crate::curve::{ScoredOutcome, SuccessCoverageCurve};
use crate::method::{Method, MethodError, SampleRequest};
use crate::registry::Registry;
use crate::sectors::sectors;

use super::aggregate::{Summary, aggregate};
use super::config::{BenchConfig, unit_seed};
use super::error::BenchError;
use super::object::BenchObject;
use super::record::{GraspOutcome, ResultsDir, UnitKey, UnitRecord};

/// What [`run`] did, and the aggregate of every requested unit.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    pub config: BenchConfig,
    pub objects: Vec<String>,
    pub units_total: usize,
    /// Units computed by this call.
    pub units_run: usize,
    /// Units found already stored and skipped.
    pub units_skipped: usize,
    /// Grasps simulated by this call.
    pub grasps_evaluated: usize,
    pub elapsed_s: f64,
    pub summary: Summary,
}

/// Forwards cancellation to the caller's task but not progress: units run side by side,
/// and only the runner knows the overall fraction.
struct CancelOnly<'a>(&'a dyn Task);

impl Task for CancelOnly<'_> {
    fn progress(&self, _fraction: f64, _message: &str) {}
    fn is_cancelled(&self) -> bool {
        self.0.is_cancelled()
    }
}

/// Runs every (object, method, alpha, sector) of `config` that `results` does not hold
/// yet, storing each object's file after every (method, alpha) batch, then aggregates
/// all requested units. Cancelling keeps every finished unit; running again resumes.
/// Results are the same for a seed whatever the number of threads.
pub fn run(
    objects: &[BenchObject],
    registry: &Registry,
    config: &BenchConfig,
    results: &ResultsDir,
    task: &dyn Task,
) -> Result<RunReport, BenchError> {
    let start = Instant::now();
    config.validate()?;
    if objects.is_empty() {
        return Err(BenchError::BadInput("no objects to benchmark".into()));
    }
    let mut names = HashSet::new();
    for o in objects {
        if !names.insert(results.object_file(&o.name)) {
            return Err(BenchError::BadInput(format!(
                "two objects share the name {:?} (after making it a file name)",
                o.name
            )));
        }
    }
    let methods: Vec<Arc<dyn Method>> = config
        .methods
        .iter()
        .map(|m| {
            registry
                .get(m)
                .map_err(|e| BenchError::BadInput(e.to_string()))
        })
        .collect::<Result<_, _>>()?;

    let per_object = methods.len() * config.alphas_deg.len() * config.sectors.len();
    let total = objects.len() * per_object;
    let done = AtomicUsize::new(0);
    let evaluated = AtomicUsize::new(0);
    let (mut units_run, mut units_skipped) = (0, 0);
    let mut requested: Vec<UnitRecord> = Vec::with_capacity(total);
    task.checkpoint(0.0, &format!("{total} units"))?;

    for object in objects {
        let mut stored: BTreeMap<UnitKey, UnitRecord> = results
            .read_object(&object.name)?
            .into_iter()
            .map(|r| (r.key(), r))
            .collect();
        for method in &methods {
            for &alpha in &config.alphas_deg {
                let todo: Vec<usize> = config
                    .sectors
                    .iter()
                    .copied()
                    .filter(|&s| !stored.contains_key(&UnitKey::new(method.name(), alpha, s)))
                    .collect();
                let skipped = config.sectors.len() - todo.len();
                units_skipped += skipped;
                done.fetch_add(skipped, Ordering::Relaxed);
                if todo.is_empty() {
                    continue;
                }
                let outcomes: Vec<Result<UnitRecord, BenchError>> = todo
                    .par_iter()
                    .map(|&sector| {
                        let r = run_unit(object, method.as_ref(), alpha, sector, config, task);
                        if let Ok(r) = &r {
                            evaluated.fetch_add(r.grasps, Ordering::Relaxed);
                            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                            task.progress(
                                d as f64 / total as f64,
                                &format!(
                                    "{d}/{total} units ({} {} alpha {alpha})",
                                    object.name,
                                    method.name()
                                ),
                            );
                        }
                        r
                    })
                    .collect();
                // Keep the batch's finished units even when another one failed.
                let mut first_error = None;
                for r in outcomes {
                    match r {
                        Ok(r) => {
                            units_run += 1;
                            stored.insert(r.key(), r);
                        }
                        Err(e) => {
                            first_error.get_or_insert(e);
                        }
                    }
                }
                let all: Vec<UnitRecord> = stored.values().cloned().collect();
                results.write_object(&object.name, &all)?;
                if let Some(e) = first_error {
                    return Err(e);
                }
                task.checkpoint(
                    done.load(Ordering::Relaxed) as f64 / total as f64,
                    &format!("stored {}", object.name),
                )?;
            }
        }
        for method in &methods {
            for &alpha in &config.alphas_deg {
                for &s in &config.sectors {
                    if let Some(r) = stored.remove(&UnitKey::new(method.name(), alpha, s)) {
                        requested.push(r);
                    }
                }
            }
        }
    }
    task.checkpoint(1.0, "aggregating")?;
    let report = RunReport {
        config: config.clone(),
        objects: objects.iter().map(|o| o.name.clone()).collect(),
        units_total: total,
        units_run,
        units_skipped,
        grasps_evaluated: evaluated.load(Ordering::Relaxed),
        elapsed_s: start.elapsed().as_secs_f64(),
        summary: aggregate(&requested, &config.methods, &config.alphas_deg),
    };
    results.write_summary(&report)?;
    Ok(report)
}

/// Sample in the sector's cone, simulate every grasp, measure coverage of the
/// sector's ground truth.
fn run_unit(
    object: &BenchObject,
    method: &dyn Method,
    alpha_deg: f64,
    sector: usize,
    config: &BenchConfig,
    task: &dyn Task,
) -> Result<UnitRecord, BenchError> {
    let quiet = CancelOnly(task);
    quiet.checkpoint(0.0, "")?;
    let seed = unit_seed(config.seed, &object.name, method.name(), alpha_deg, sector);
    let cone = Cone::from_degrees(Vector3::from(sectors()[sector].centre), alpha_deg)
        .map_err(|e| BenchError::BadInput(format!("alpha {alpha_deg}: {e}")))?;
    let request = SampleRequest {
        cone,
        n: config.grasps_per_sector,
        seed,
    };
    let t0 = Instant::now();
    let sampled = method
        .sample(&object.input, &request, &quiet)
        .map_err(|e| match e {
            MethodError::Cancelled(c) => BenchError::Cancelled(c),
            source => BenchError::Method {
                object: object.name.clone(),
                method: method.name().to_string(),
                source: Box::new(source),
            },
        })?;
    let sample_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t1 = Instant::now();
    let object_from_sample = object.sample_from_object.inverse();
    let in_object: Vec<_> = sampled
        .grasps
        .iter()
        .map(|g| g.grasp.transformed_by(&object_from_sample))
        .collect();
    let mut eval = config.eval.clone();
    eval.seed = seed;
    let sim = capgrasp_sim::evaluate(&object.mesh, &in_object, &eval, &quiet)
        .map_err(|Cancelled| BenchError::Cancelled(Cancelled))?;
    let eval_ms = t1.elapsed().as_secs_f64() * 1e3;

    let truth = object.ground_truth_in(sector);
    let mut verdicts = BTreeMap::new();
    let outcomes: Vec<GraspOutcome> = sampled
        .grasps
        .iter()
        .zip(&sim)
        .map(|(g, s)| {
            let name = serde_json::to_value(s.verdict)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| format!("{:?}", s.verdict));
            *verdicts.entry(name).or_insert(0) += 1;
            GraspOutcome {
                score: g.score,
                success: s.success,
                in_cone: cone.contains(&g.grasp.approach()),
                covers: truth
                    .iter()
                    .copied()
                    .filter(|&t| {
                        config
                            .coverage
                            .covers(&g.grasp, &object.ground_truth[t as usize])
                    })
                    .collect(),
                physics_decided: Some(matches!(
                    s.decided_by,
                    capgrasp_sim::evaluate::DecidedBy::Physics
                )),
            }
        })
        .collect();
    let curve = unit_curve(&outcomes, truth);
    let grasps = outcomes.len();
    let successes = outcomes.iter().filter(|o| o.success).count();
    let covered: HashSet<u32> = outcomes
        .iter()
        .flat_map(|o| o.covers.iter().copied())
        .collect();
    Ok(UnitRecord {
        object: object.name.clone(),
        method: method.name().to_string(),
        alpha_deg,
        sector,
        seed,
        requested: config.grasps_per_sector,
        grasps,
        successes,
        ground_truth: truth.len(),
        covered: covered.len(),
        // A filtering method that kept nothing still reports its (zero) in-cone
        // fraction: dropping it would make small cones look better than they are.
        kept_ratio: sampled.kept_ratio.is_finite().then_some(sampled.kept_ratio),
        success_rate: (grasps > 0).then(|| successes as f64 / grasps as f64),
        auc: (!truth.is_empty()).then_some(curve.auc),
        sample_ms,
        eval_ms,
        verdicts,
        spread: crate::spread::spread(&sampled.grasps.iter().map(|g| g.grasp).collect::<Vec<_>>()),
        outcomes,
    })
}

/// The unit's own curve: coverage of the sector's ground truth (`truth`, object-level
/// indices) by the unit's grasps.
fn unit_curve(outcomes: &[GraspOutcome], truth: &[u32]) -> SuccessCoverageCurve {
    let local: BTreeMap<u32, usize> = truth.iter().enumerate().map(|(i, &t)| (t, i)).collect();
    let scored: Vec<ScoredOutcome> = outcomes
        .iter()
        .map(|o| ScoredOutcome {
            score: o.score as f64,
            success: o.success,
            covers: o
                .covers
                .iter()
                .filter_map(|t| local.get(t).copied())
                .collect(),
        })
        .collect();
    SuccessCoverageCurve::compute(&scored, truth.len())
}
