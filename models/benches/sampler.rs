//! Speed bars of issue 5: sample + score 200 grasps on a 1024-point cloud, and 20
//! constrained Metropolis-Hastings steps on 200 grasps, for the shipped (small)
//! configuration; plus a 1024^3 f32 matmul to measure this machine's peak, so the
//! fraction of peak the forward pass reaches can be reported.
//!
//! Run: `cargo bench -p capgrasp-models --bench sampler`. The weights are freshly
//! initialised: the cost of a forward pass does not depend on their values.

use std::hint::black_box;
use std::time::{Duration, Instant};

use candle_core::{Device, Tensor};
use capgrasp_models::conditioning::PreparedCloud;
use capgrasp_models::nets::{CvaeConfig, DiscriminatorConfig};
use capgrasp_models::refine::{GraspScorer, RefineConfig, metropolis_hastings};
use capgrasp_models::task::Silent;
use capgrasp_models::weights::{
    build_cvae, build_discriminator, default_weights_dir, read_model_config,
};
use capgrasp_models::{ApproachSpace, Cone, RefineMode, Sampler};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn sphere_cloud(n: usize) -> Vec<Point3<f32>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    (0..n)
        .map(|_| {
            let v = Vector3::new(
                rng.random::<f32>() - 0.5,
                rng.random::<f32>() - 0.5,
                rng.random::<f32>() - 0.5,
            );
            Point3::from(v.normalize() * 0.05 + Vector3::new(0.0, 0.0, 0.6))
        })
        .collect()
}

/// The shipped configs when weights exist, else the small defaults.
fn configs() -> (CvaeConfig, DiscriminatorConfig) {
    let dir = default_weights_dir();
    let s = read_model_config(&dir.join("sampler.json")).unwrap_or_else(|_| CvaeConfig::small());
    let d = read_model_config(&dir.join("discriminator.json"))
        .unwrap_or_else(|_| DiscriminatorConfig::small());
    (s, d)
}

fn time<F: FnMut()>(mut f: F, reps: usize) -> f64 {
    f();
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    t.elapsed().as_secs_f64() / reps as f64
}

fn bench(c: &mut Criterion) {
    let dev = Device::Cpu;
    let (sc, dc) = configs();
    let (cvae, _vs) = build_cvae(&sc, &dev).unwrap();
    let (disc, _vd) = build_discriminator(&dc, &dev).unwrap();
    let sampler = Sampler::new(cvae, disc.clone(), dev.clone());
    let cloud = sphere_cloud(4000);
    let cone = Cone::from_degrees(Vector3::new(0.0, -1.0, -0.3), 45.0).unwrap();

    // Peak: 1024^3 f32 matmul through candle (same gemm kernels as the networks).
    let a = Tensor::randn(0f32, 1.0, (1024, 1024), &dev).unwrap();
    let b = Tensor::randn(0f32, 1.0, (1024, 1024), &dev).unwrap();
    let mm = time(|| drop(black_box(a.matmul(&b).unwrap())), 20);
    let peak = 2.0 * 1024f64.powi(3) / mm;

    let sample_s = time(
        || {
            drop(black_box(
                sampler
                    .sample(&cloud, &cone, 200, RefineMode::None, 3, &Silent)
                    .unwrap(),
            ))
        },
        10,
    );
    let flops = 200.0
        * (sc.backbone.flops_per_sample(sc.latent + 1, 0) + dc.backbone.flops_per_sample(0, 6));

    let prepared = PreparedCloud::new(&dc.backbone, &cloud).unwrap();
    let space = ApproachSpace::for_cone(&cone);
    let pts = prepared.in_approach_space(&space);
    let scorer = GraspScorer {
        discriminator: &disc,
        cloud: &pts,
        grouping: &prepared.grouping,
        device: &dev,
    };
    let gen_cloud = PreparedCloud::new(&sc.backbone, &cloud).unwrap();
    let starts = sampler
        .generate(&gen_cloud, &space, cone.half_angle(), 200, 5, &Silent)
        .unwrap();
    let cone_a = Cone::new(-Vector3::y(), cone.half_angle()).unwrap();
    let cfg = RefineConfig::default();
    let mh_s = time(
        || {
            drop(black_box(
                metropolis_hastings(&scorer, &starts, Some(&cone_a), &cfg, 9, &Silent).unwrap(),
            ))
        },
        3,
    );

    println!(
        "capgrasp-bench matmul_1024_ms={:.2} peak_gflops={:.1} sample_score_200_ms={:.1} forward_gflops={:.1} \
         fraction_of_peak={:.3} constrained_mh_20x200_ms={:.0} threads={}",
        mm * 1e3,
        peak / 1e9,
        sample_s * 1e3,
        flops / sample_s / 1e9,
        flops / sample_s / peak,
        mh_s * 1e3,
        rayon::current_num_threads(),
    );

    let mut g = c.benchmark_group("capgrasp");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function("matmul_1024", |bch| bch.iter(|| a.matmul(&b).unwrap()));
    g.bench_function("sample_and_score_200", |bch| {
        bch.iter(|| {
            sampler
                .sample(&cloud, &cone, 200, RefineMode::None, 3, &Silent)
                .unwrap()
        })
    });
    g.bench_function("constrained_mh_20_steps_200", |bch| {
        bch.iter(|| metropolis_hastings(&scorer, &starts, Some(&cone_a), &cfg, 9, &Silent).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
