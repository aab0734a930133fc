//! Full-protocol throughput (analytic gate, close, gravity, linear + angular shake)
//! on the ACRONYM mug's grasps, rayon over grasps with independent worlds.
//! Target: >= 100 grasps/s on 2 cores.

use std::hint::black_box;

use capgrasp_models::task::Silent;
use capgrasp_sim::{EvalConfig, ObjectMesh, evaluate};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

#[path = "../tests/common/mod.rs"]
mod common;

fn bench(c: &mut Criterion) {
    let d = capgrasp_sim::acronym::read(&common::data(common::MUG_H5)).expect("ACRONYM mug");
    let mesh: ObjectMesh =
        common::load_obj(&common::data(common::MUG_OBJ), d.scale.expect("scale"));
    // Grasps that reach physics (collision-free, closing on the object).
    // CAPGRASP_SIM_CONFIG may hold a JSON config to compare settings.
    let cfg: EvalConfig = std::env::var("CAPGRASP_SIM_CONFIG")
        .ok()
        .map(|s| serde_json::from_str(&s).expect("CAPGRASP_SIM_CONFIG is a JSON EvalConfig"))
        .unwrap_or_default();
    // The one-off decomposition is not part of the per-grasp time.
    let _ = mesh.convex_pieces_at(mesh.vhacd_resolution(cfg.physics.vhacd_voxel_size));
    let pre = evaluate(&mesh, &d.grasps, &cfg, &Silent).expect("not cancelled");
    let grasps: Vec<_> = d
        .grasps
        .iter()
        .zip(&pre)
        .filter(|(_, o)| o.physics_success.is_some())
        .map(|(g, _)| *g)
        .take(200)
        .collect();
    let mut g = c.benchmark_group("physics");
    g.throughput(Throughput::Elements(grasps.len() as u64));
    g.sample_size(10);
    g.bench_function("full_protocol_200_grasps", |b| {
        b.iter(|| black_box(evaluate(&mesh, &grasps, &cfg, &Silent).expect("not cancelled")))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
