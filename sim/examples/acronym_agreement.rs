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
        let mut data = acronym::read(&common::shared(h5)).expect("ACRONYM file");
        data.grasps.truncate(limit);
        if let Some(l) = data.labels.as_mut() {
            l.truncate(limit);
        }
        let mesh = common::load_obj(&common::shared(obj), data.scale.expect("scale"));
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
        let mut verdicts = std::collections::BTreeMap::new();
        for (o, l) in outcomes.iter().zip(data.labels.as_ref().unwrap()) {
            *verdicts
                .entry((format!("{:?}", o.verdict), *l))
                .or_insert(0usize) += 1;
        }
        println!("verdict x label: {verdicts:?}");
    }
}
