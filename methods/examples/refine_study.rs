//! Refinement study on the held-out objects the benchmark does NOT use, so refinement
//! settings can be chosen without looking at the benchmark's test objects.
//!
//! `cargo run --release -p capgrasp-methods --example refine_study -- DATASET WEIGHTS
//!  VARIANTS.json [N_GRASPS] [ALPHAS] [SECTOR_STEP] [MAX_OBJECTS]`
//!
//! The objects are the held-out objects left out by `--objects 20 --pick spread` (the
//! benchmark's test set). VARIANTS.json is a list of `{"name", "refine":
//! "none|constrained|unconstrained|gradient", "config": {RefineConfig fields},
//! "smoothing": {ScoreSmoothing fields} (absent: the plain score)}`. Per
//! variant it prints the success rate of all grasps and of each unit's 10 best-scored
//! grasps (the benchmark's figures), the mean score, and the mean within-unit ROC AUC
//! of the score against simulated success.

use std::path::PathBuf;

use capgrasp_methods::benchmark::{CloudSource, ObjectPick, load_held_out, pick_indices};
use capgrasp_methods::sectors::sectors;
use capgrasp_models::geometry::Cone;
use capgrasp_models::refine::{RefineConfig, ScoreSmoothing};
use capgrasp_models::sampler::{RefineMode, Sampler};
use capgrasp_models::task::Silent as NoTask;
use nalgebra::Vector3;
use serde::Deserialize;

#[derive(Deserialize)]
struct Variant {
    name: String,
    refine: String,
    #[serde(default)]
    config: serde_json::Value,
    /// How grasps are scored after refinement; absent: the plain score.
    #[serde(default)]
    smoothing: Option<ScoreSmoothing>,
}

/// ROC AUC of `score` for `success` (0.5 for ties), None when one class is empty.
fn roc_auc(pairs: &[(f32, bool)]) -> Option<f64> {
    let pos: Vec<f32> = pairs.iter().filter(|p| p.1).map(|p| p.0).collect();
    let neg: Vec<f32> = pairs.iter().filter(|p| !p.1).map(|p| p.0).collect();
    if pos.is_empty() || neg.is_empty() {
        return None;
    }
    let mut wins = 0.0;
    for p in &pos {
        for n in &neg {
            wins += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
        }
    }
    Some(wins / (pos.len() * neg.len()) as f64)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        return Err("usage: refine_study DATASET WEIGHTS VARIANTS.json [N] [ALPHAS] [SECTOR_STEP] [MAX_OBJECTS]".into());
    }
    let dataset = PathBuf::from(&args[1]);
    let weights = PathBuf::from(&args[2]);
    let variants: Vec<Variant> = serde_json::from_str(&std::fs::read_to_string(&args[3])?)?;
    let n: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(200);
    let alphas: Vec<f64> = args
        .get(5)
        .map(|s| s.split(',').map(|a| a.parse()).collect::<Result<_, _>>())
        .transpose()?
        .unwrap_or_else(|| vec![30.0, 60.0, 90.0]);
    let sector_step: usize = args.get(6).map(|s| s.parse()).transpose()?.unwrap_or(4);
    let max_objects: usize = args
        .get(7)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(usize::MAX);

    let all = load_held_out(&dataset, None, ObjectPick::First, CloudSource::View)?;
    let test = pick_indices(all.len(), Some(20), ObjectPick::Spread);
    let objects: Vec<_> = all
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !test.contains(i))
        .map(|(_, o)| o)
        .take(max_objects)
        .collect();
    eprintln!(
        "{} validation objects, alphas {alphas:?}, every {sector_step}th sector, {n} grasps",
        objects.len()
    );
    let mut sampler = Sampler::load(&weights)?;
    let eval = capgrasp_sim::EvalConfig::default();
    println!("variant\tsuccess\ttop10\tmean_score\tunit_auc\tunits");
    for v in &variants {
        let mode: RefineMode = v.refine.parse()?;
        let mut cfg = serde_json::to_value(RefineConfig::default())?;
        if let (Some(base), Some(over)) = (cfg.as_object_mut(), v.config.as_object()) {
            for (k, val) in over {
                base.insert(k.clone(), val.clone());
            }
        }
        sampler.refine = serde_json::from_value(cfg)?;
        sampler.smoothing = v.smoothing.clone().unwrap_or_else(ScoreSmoothing::none);
        let (mut succ, mut total, mut top_s, mut top_n) = (0usize, 0usize, 0usize, 0usize);
        let (mut score_sum, mut aucs) = (0f64, Vec::new());
        let t0 = std::time::Instant::now();
        for obj in &objects {
            let object_from_sample = obj.sample_from_object.inverse();
            for &alpha in &alphas {
                for sector in (0..sectors().len()).step_by(sector_step) {
                    let seed = (sector as u64) << 16 ^ alpha as u64 ^ obj.name.len() as u64;
                    let cone = Cone::from_degrees(Vector3::from(sectors()[sector].centre), alpha)?;
                    let out = sampler.sample(&obj.input.cloud, &cone, n, mode, seed, &NoTask)?;
                    let in_object: Vec<_> = out
                        .grasps
                        .iter()
                        .map(|g| g.grasp.transformed_by(&object_from_sample))
                        .collect();
                    let mut e = eval.clone();
                    e.seed = seed;
                    let sim = capgrasp_sim::evaluate(&obj.mesh, &in_object, &e, &NoTask)
                        .map_err(|_| "cancelled")?;
                    let scores: Vec<f32> = out.grasps.iter().map(|g| g.score).collect();
                    let mut pairs: Vec<(f32, bool)> = scores
                        .iter()
                        .zip(&sim)
                        .map(|(s, o)| (*s, o.success))
                        .collect();
                    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
                    succ += pairs.iter().filter(|p| p.1).count();
                    total += pairs.len();
                    top_s += pairs.iter().take(10).filter(|p| p.1).count();
                    top_n += pairs.len().min(10);
                    score_sum += pairs.iter().map(|p| f64::from(p.0)).sum::<f64>();
                    aucs.extend(roc_auc(&pairs));
                }
            }
        }
        println!(
            "{}\t{:.4}\t{:.4}\t{:.4}\t{:.4}\t{} ({:.0} s)",
            v.name,
            succ as f64 / total as f64,
            top_s as f64 / top_n as f64,
            score_sum / total as f64,
            aucs.iter().sum::<f64>() / aucs.len().max(1) as f64,
            aucs.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
