//! The discriminator's ROC AUC on a dataset's held-out labelled grasps (issue 5's bar).
//!
//! `cargo run --release -p capgrasp-methods --example discriminator_auc -- DATASET [WEIGHTS] [OBJECTS]`
//! (WEIGHTS defaults to the shipped `models/weights`; OBJECTS to all held-out objects).
//! Prints one JSON object.

use std::path::PathBuf;

use capgrasp_methods::benchmark::discriminator_auc;
use capgrasp_models::sampler::Sampler;
use capgrasp_models::task::Silent;

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(dataset) = args.next().map(PathBuf::from) else {
        eprintln!("usage: discriminator_auc DATASET [WEIGHTS] [OBJECTS]");
        std::process::exit(2);
    };
    let weights = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(capgrasp_models::weights::default_weights_dir);
    let objects = args.next().and_then(|s| s.parse().ok());
    let sampler = match Sampler::load(&weights) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("cannot load weights from {}: {e}", weights.display());
            std::process::exit(2);
        }
    };
    match discriminator_auc(&dataset, &sampler, objects, usize::MAX, &Silent) {
        Ok(report) => println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("report serialises")
        ),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    }
}
