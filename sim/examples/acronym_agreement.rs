//! Agreement of the analytic stage, the physics stage and their combination with
//! ACRONYM's FleX labels on the two example objects, with ONE config.
//!
//! `cargo run --release -p capgrasp-sim --example acronym_agreement [CONFIG.json] [LIMIT]`

#[path = "../tests/common/mod.rs"]
mod common;

use capgrasp_models::task::Silent;
use capgrasp_sim::EvalConfig;
use capgrasp_sim::acronym;
use capgrasp_sim::agreement::acronym_agreement;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let config: EvalConfig = match args.get(1).filter(|a| a.as_str() != "-") {
        Some(p) => serde_json::from_str(&std::fs::read_to_string(p).expect("config file"))
            .expect("config JSON"),
        None => EvalConfig::default(),
    };
    let limit: usize = args
        .get(2)
        .map(|s| s.parse().expect("limit"))
        .unwrap_or(usize::MAX);
    println!("config: {}", serde_json::to_string(&config).unwrap());
    for (obj, h5) in [
        (common::MUG_OBJ, common::MUG_H5),
        (common::TABLE_OBJ, common::TABLE_H5),
    ] {
        let mut data = acronym::read(&common::data(h5)).expect("ACRONYM file");
        data.grasps.truncate(limit);
        if let Some(l) = data.labels.as_mut() {
            l.truncate(limit);
        }
        let mesh = common::load_obj(&common::data(obj), data.scale.expect("scale"));
        let t = std::time::Instant::now();
        let (outcomes, agreement) =
            acronym_agreement(&mesh, &data, &config, &Silent).expect("agreement");
        let collisions = outcomes.iter().filter(|o| o.collided()).count();
        println!(
            "{obj}: {} grasps, {} labelled positive, {collisions} collisions, {:.1} s",
            outcomes.len(),
            data.labels.as_ref().unwrap().iter().filter(|l| **l).count(),
            t.elapsed().as_secs_f64()
        );
        println!("{}", serde_json::to_string_pretty(&agreement).unwrap());
        // Per-grasp outcomes for offline analysis: OUTCOMES_DIR=/some/dir.
        if let Ok(dir) = std::env::var("OUTCOMES_DIR") {
            let name = std::path::Path::new(obj)
                .file_stem()
                .unwrap()
                .to_string_lossy();
            let path = std::path::Path::new(&dir).join(format!("{name}.json"));
            std::fs::write(&path, serde_json::to_string(&outcomes).unwrap())
                .expect("write outcomes");
            let path = std::path::Path::new(&dir).join(format!("{name}.labels.json"));
            std::fs::write(&path, serde_json::to_string(&data.labels).unwrap())
                .expect("write labels");
        }
        // Held-out check: even-indexed grasps vs odd-indexed ones (the few calibrated
        // parameters were chosen looking at both; agreement on each half shows how
        // much the numbers depend on the particular grasps).
        let labels = data.labels.as_ref().unwrap();
        for (half, name) in [(0usize, "even"), (1, "odd")] {
            let pick =
                |v: &[bool]| -> Vec<bool> { v.iter().skip(half).step_by(2).copied().collect() };
            let l = pick(labels);
            let a: Vec<bool> = outcomes.iter().map(|o| o.analytic_success).collect();
            let p: Vec<bool> = outcomes
                .iter()
                .map(|o| o.physics_success.unwrap_or(false))
                .collect();
            let c: Vec<bool> = outcomes.iter().map(|o| o.success).collect();
            let acc = |pred: &[bool]| {
                capgrasp_sim::Agreement::new(&pick(pred), &l)
                    .map(|x| x.accuracy)
                    .unwrap_or(f64::NAN)
            };
            println!(
                "{name} half: accuracy analytic {:.3} physics {:.3} combined {:.3}",
                acc(&a),
                acc(&p),
                acc(&c)
            );
        }
        let mut verdicts = std::collections::BTreeMap::new();
        for (o, l) in outcomes.iter().zip(data.labels.as_ref().unwrap()) {
            *verdicts
                .entry((format!("{:?}", o.verdict), *l))
                .or_insert(0usize) += 1;
        }
        println!("verdict x label: {verdicts:?}");
        for want in [true, false] {
            for (name, f) in [
                (
                    "width",
                    (|o: &capgrasp_sim::Outcome| o.closing_width.unwrap_or(-1.0))
                        as fn(&capgrasp_sim::Outcome) -> f64,
                ),
                ("quality", |o: &capgrasp_sim::Outcome| o.quality),
                ("rays", |o: &capgrasp_sim::Outcome| {
                    o.contacts
                        .iter()
                        .map(|c| c.rays as f64)
                        .fold(f64::INFINITY, f64::min)
                }),
                ("slip", |o: &capgrasp_sim::Outcome| {
                    o.object_motion.map(|m| m.shaking_linear).unwrap_or(-1.0)
                }),
                ("closing_motion", |o: &capgrasp_sim::Outcome| {
                    o.object_motion.map(|m| m.closing_linear).unwrap_or(-1.0)
                }),
            ] {
                let mut v: Vec<f64> = outcomes
                    .iter()
                    .zip(data.labels.as_ref().unwrap())
                    .filter(|(_, l)| **l == want)
                    .map(|(o, _)| f(o))
                    .collect();
                v.sort_by(f64::total_cmp);
                let q = |p: f64| v[((v.len() - 1) as f64 * p) as usize];
                println!(
                    "label {want}: {name} 10% {:.3} 25% {:.3} 50% {:.3} 75% {:.3} 90% {:.3}",
                    q(0.1),
                    q(0.25),
                    q(0.5),
                    q(0.75),
                    q(0.9)
                );
            }
            let mut mus: Vec<f64> = outcomes
                .iter()
                .zip(data.labels.as_ref().unwrap())
                .filter(|(_, l)| **l == want)
                .map(|(o, _)| o.min_mu.unwrap_or(f64::INFINITY))
                .collect();
            mus.sort_by(f64::total_cmp);
            let q = |f: f64| mus[((mus.len() - 1) as f64 * f) as usize];
            println!(
                "label {want}: min_mu quantiles 10% {:.2} 25% {:.2} 50% {:.2} 75% {:.2} 90% {:.2}",
                q(0.1),
                q(0.25),
                q(0.5),
                q(0.75),
                q(0.9)
            );
        }
    }
}
