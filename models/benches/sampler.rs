//! Speed bars of issue 5: sample + score 200 grasps on a 1024-point cloud, and 20
//! constrained Metropolis-Hastings steps on 200 grasps, for the shipped (small)
//! configuration; plus a 1024^3 f32 matmul to measure this machine's peak, so the
//! fraction of peak the forward pass reaches can be reported.
//!
//! The backbone forward passes of 200 samples are also timed both ways in the same run:
//! the candle graph (training, gradients) and the fused inference path that sampling and
//! scoring use, with their fraction of the measured matmul peak.
//!
//! The cloud-based feasibility term is timed on 200 grasps x 1024 points (the
//! discriminator's cloud in the approach space, the sampler's own grasps).
//!
//! Run: `cargo bench -p capgrasp-models --bench sampler`. The weights are freshly
//! initialised: the cost of a forward pass does not depend on their values.

use std::hint::black_box;
use std::time::{Duration, Instant};

use candle_core::{Device, Tensor};
use capgrasp_models::conditioning::PreparedCloud;
use capgrasp_models::conditioning::{control_point_shape, control_points_f32};
use capgrasp_models::feasibility::{CloudFeasibility, FeasibilityConfig};
use capgrasp_models::nets::pointnet2::points_tensor;
use capgrasp_models::nets::{
    BatchGrouping, CvaeConfig, DiscriminatorConfig, GroupingSample, PointNet2,
};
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

/// Graph and fused forward passes of one backbone batch.
struct ForwardCase<'a> {
    net: &'a PointNet2,
    grouping: BatchGrouping,
    positions: Tensor,
    features: Option<Tensor>,
    flops: f64,
}

impl ForwardCase<'_> {
    fn graph(&self) -> Tensor {
        self.net
            .forward(&self.grouping, &self.positions, self.features.as_ref())
            .unwrap()
    }

    fn fused(&self) -> Tensor {
        self.net
            .forward_fused(&self.grouping, &self.positions, self.features.as_ref())
            .unwrap()
    }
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
    let feasibility = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
    let feasibility_s = time(|| drop(black_box(feasibility.scores(&starts, &pts))), 20);
    let mh_s = time(
        || {
            drop(black_box(
                metropolis_hastings(&scorer, &starts, Some(&cone_a), &cfg, 9, &Silent).unwrap(),
            ))
        },
        3,
    );

    // The two backbones alone, 200 samples each: decoder (z + alpha per sample) and
    // discriminator (the 6 control points of 200 generated grasps as prefixes).
    let vm = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vm, candle_core::DType::F32, &dev);
    let decoder = PointNet2::new(&sc.backbone, sc.latent + 1, false, vb.pp("decoder")).unwrap();
    let disc_net = PointNet2::new(&dc.backbone, 0, true, vb.pp("discriminator")).unwrap();
    let gen_pts = gen_cloud.in_approach_space(&space);
    let no_prefix: Vec<GroupingSample<'_>> = (0..200)
        .map(|_| GroupingSample {
            grouping: &gen_cloud.grouping,
            cloud: &gen_pts,
            prefix: &[],
        })
        .collect();
    let clouds_200 = |pts: &[Point3<f32>]| {
        BatchGrouping::clouds_tensor(&[pts], &dev)
            .unwrap()
            .broadcast_as((200, pts.len(), 3))
            .unwrap()
            .contiguous()
            .unwrap()
    };
    let dec_g = BatchGrouping::new(&sc.backbone, &no_prefix, &dev).unwrap();
    let dec_pos = dec_g.positions(None, &clouds_200(&gen_pts)).unwrap();
    let decoder_case = ForwardCase {
        net: &decoder,
        grouping: dec_g,
        positions: dec_pos,
        features: Some(Tensor::randn(0f32, 1.0, (200, sc.latent + 1), &dev).unwrap()),
        flops: 200.0 * sc.backbone.flops_per_sample(sc.latent + 1, 0),
    };
    let prefixes: Vec<Vec<Point3<f32>>> = starts.iter().map(control_points_f32).collect();
    let with_prefix: Vec<GroupingSample<'_>> = prefixes
        .iter()
        .map(|p| GroupingSample {
            grouping: &prepared.grouping,
            cloud: &pts,
            prefix: p,
        })
        .collect();
    let shape = control_point_shape();
    let disc_g =
        BatchGrouping::with_rigid_prefix(&dc.backbone, &with_prefix, &shape, &dev).unwrap();
    let pre = points_tensor(&prefixes, &dev).unwrap();
    let disc_pos = disc_g.positions(Some(&pre), &clouds_200(&pts)).unwrap();
    let disc_case = ForwardCase {
        net: &disc_net,
        grouping: disc_g,
        positions: disc_pos,
        features: None,
        flops: 200.0 * dc.backbone.flops_per_sample(0, 6),
    };
    // The same discriminator batch with a separate copy of the cloud per sample: nothing
    // is shared across samples, so this is the fused path's raw arithmetic rate (with one
    // shared cloud, object-only groups are computed once, and the rate counted in nominal
    // FLOPs can exceed the peak).
    let copies: Vec<Vec<Point3<f32>>> = (0..200).map(|_| pts.clone()).collect();
    let unshared: Vec<GroupingSample<'_>> = prefixes
        .iter()
        .zip(&copies)
        .map(|(p, c)| GroupingSample {
            grouping: &prepared.grouping,
            cloud: c,
            prefix: p,
        })
        .collect();
    let unshared_case = ForwardCase {
        net: &disc_net,
        grouping: BatchGrouping::with_rigid_prefix(&dc.backbone, &unshared, &shape, &dev).unwrap(),
        positions: disc_case.positions.clone(),
        features: None,
        flops: disc_case.flops,
    };
    for (name, case) in [
        ("decoder", &decoder_case),
        ("discriminator", &disc_case),
        ("discriminator_unshared", &unshared_case),
    ] {
        let graph = time(|| drop(black_box(case.graph())), 5);
        let fused = time(|| drop(black_box(case.fused())), 10);
        let diff = (case.graph() - case.fused())
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        println!(
            "capgrasp-bench {name}_forward_200 graph_ms={:.1} fused_ms={:.1} speedup={:.2} \
             graph_fraction_of_peak={:.3} fused_fraction_of_peak={:.3} max_abs_diff={diff:.2e}",
            graph * 1e3,
            fused * 1e3,
            graph / fused,
            case.flops / graph / peak,
            case.flops / fused / peak,
        );
    }

    println!(
        "capgrasp-bench matmul_1024_ms={:.2} peak_gflops={:.1} sample_score_200_ms={:.1} forward_gflops={:.1} \
         fraction_of_peak={:.3} constrained_mh_20x200_ms={:.0} feasibility_200x{}_ms={:.2} threads={}",
        mm * 1e3,
        peak / 1e9,
        sample_s * 1e3,
        flops / sample_s / 1e9,
        flops / sample_s / peak,
        mh_s * 1e3,
        pts.len(),
        feasibility_s * 1e3,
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
    g.bench_function("feasibility_200x1024", |bch| {
        bch.iter(|| feasibility.scores(&starts, &pts))
    });
    // What `capgrasp sample -n 200` runs: the shipped weights (feasibility term on, as
    // loaded by the CLI) on a 6 cm object (2048 points on a sphere of radius 3 cm),
    // without refinement (capgrasp-nr) and with constrained refinement (capgrasp-cr).
    if let Ok(shipped) = Sampler::load(&default_weights_dir()) {
        let small: Vec<Point3<f32>> = sphere_cloud(2048)
            .iter()
            .map(|p| Point3::from((p.coords - Vector3::new(0.0, 0.0, 0.6)) * 0.6))
            .collect();
        let down = Cone::from_degrees(Vector3::new(0.0, 0.0, -1.0), 60.0).unwrap();
        for (name, refine) in [
            ("capgrasp_nr_200_shipped", RefineMode::None),
            ("capgrasp_cr_200_shipped", RefineMode::Constrained),
        ] {
            g.bench_function(name, |bch| {
                bch.iter(|| {
                    shipped
                        .sample(&small, &down, 200, refine, 7, &Silent)
                        .unwrap()
                })
            });
        }
    }
    g.bench_function("decoder_forward_200_graph", |bch| {
        bch.iter(|| decoder_case.graph())
    });
    g.bench_function("decoder_forward_200_fused", |bch| {
        bch.iter(|| decoder_case.fused())
    });
    g.bench_function("discriminator_forward_200_graph", |bch| {
        bch.iter(|| disc_case.graph())
    });
    g.bench_function("discriminator_forward_200_fused", |bch| {
        bch.iter(|| disc_case.fused())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
