//! Analytic-stage throughput on a ~2,000-triangle object (the ACRONYM mug, 2,334
//! triangles) with its 2,000 ACRONYM grasps, rayon over grasps on all cores.
//! Target: >= 10,000 grasps/s on 2 cores.

use std::hint::black_box;

use capgrasp_models::task::Silent;
use capgrasp_sim::config::Stage;
use capgrasp_sim::{EvalConfig, ObjectMesh, evaluate};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

#[path = "../tests/common/mod.rs"]
mod common;

fn mug() -> (ObjectMesh, Vec<capgrasp_models::Grasp>) {
    let d = capgrasp_sim::acronym::read(&common::data(common::MUG_H5)).expect("ACRONYM mug");
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), d.scale.expect("scale"));
    (mesh, d.grasps)
}

fn bench(c: &mut Criterion) {
    let (mesh, grasps) = mug();
    let mut g = c.benchmark_group("analytic");
    g.throughput(Throughput::Elements(grasps.len() as u64));
    g.sample_size(20);
    for (name, samples) in [("default_quality4", 4usize), ("no_quality", 0)] {
        let mut cfg = EvalConfig {
            stage: Stage::Analytic,
            ..EvalConfig::default()
        };
        cfg.analytic.quality_samples = samples;
        g.bench_function(name, |b| {
            b.iter(|| black_box(evaluate(&mesh, &grasps, &cfg, &Silent).expect("not cancelled")))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
