//! Rays per second of the simulated depth camera (parry3d BVH ray casts), and the cost
//! of one full view (render + noise + FPS to 1024 points).
//! `cargo bench -p capgrasp-dataset --bench camera`

use capgrasp_dataset::ObjectMesh;
use capgrasp_dataset::camera::{CameraConfig, look_at, render, render_view};
use capgrasp_dataset::procedural::{self, ShapeKind};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Point3, Vector3};

fn objects() -> Vec<(&'static str, ObjectMesh)> {
    let mut out = vec![(
        "mug",
        ObjectMesh::from_parts(procedural::generate(ShapeKind::Mug, 1)).expect("mug"),
    )];
    // A blob vendored for the tests (tests/data/README.md).
    let blob = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/data/objects/random/001.obj"
    );
    let m = capgrasp_dataset::objects::load_mesh_file(std::path::Path::new(blob), 0.015)
        .expect("blob 001");
    out.push(("blob_001", ObjectMesh::single(m).expect("blob")));
    out
}

fn bench(c: &mut Criterion) {
    let cfg = CameraConfig::default();
    let pose = look_at(
        &Point3::new(0.25, -0.3, 0.2),
        &Point3::origin(),
        &Vector3::z(),
    )
    .expect("pose");
    for (name, o) in objects() {
        let (_, rays) = render(&o, &cfg.intrinsics, &pose);
        let mut g = c.benchmark_group(format!("camera_{name}"));
        g.throughput(Throughput::Elements(rays as u64));
        g.bench_function("rays", |b| b.iter(|| render(&o, &cfg.intrinsics, &pose)));
        g.throughput(Throughput::Elements(1));
        g.bench_function("view_1024", |b| b.iter(|| render_view(&o, &cfg, &pose, 3)));
        g.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
