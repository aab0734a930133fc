//! The same seed gives bit-identical outcomes, whatever the rayon thread count.

mod common;

use capgrasp_models::Grasp;
use capgrasp_models::task::{CancelFlag, Silent};
use capgrasp_sim::{EvalConfig, evaluate};

fn run(threads: usize, grasps: &[Grasp], cfg: &EvalConfig) -> Vec<capgrasp_sim::Outcome> {
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), 0.0002682457830986903);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| evaluate(&mesh, grasps, cfg, &Silent).unwrap())
}

#[test]
fn same_seed_same_outcomes_on_one_and_two_threads() {
    let data = capgrasp_sim::acronym::read(&common::data(common::MUG_H5)).unwrap();
    let grasps: Vec<Grasp> = data.grasps.iter().copied().step_by(50).take(40).collect();
    let cfg = EvalConfig {
        seed: 7,
        ..EvalConfig::default()
    };
    let a = run(1, &grasps, &cfg);
    let b = run(2, &grasps, &cfg);
    let c = run(2, &grasps, &cfg);
    assert_eq!(a, b);
    assert_eq!(b, c);
    assert!(
        a.iter().any(|o| o.physics_success.is_some()),
        "physics must have run"
    );
    // A different seed changes the perturbations behind the quality.
    let other = run(
        2,
        &grasps,
        &EvalConfig {
            seed: 8,
            ..cfg.clone()
        },
    );
    assert!(a.iter().zip(&other).any(|(x, y)| x.quality != y.quality));
}

#[test]
fn cancellation_stops_the_evaluation() {
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), 0.0002682457830986903);
    let data = capgrasp_sim::acronym::read(&common::data(common::MUG_H5)).unwrap();
    let flag = CancelFlag::default();
    flag.cancel();
    assert!(evaluate(&mesh, &data.grasps, &EvalConfig::default(), &flag).is_err());
}
