//! Times the parts of the analytic stage on the ACRONYM mug, one thread (diagnostics).

#[path = "../tests/common/mod.rs"]
mod common;

use capgrasp_sim::analytic::{HandGeometry, analyze, collision};
use capgrasp_sim::config::AnalyticConfig;

fn main() {
    let d = capgrasp_sim::acronym::read(&common::data(common::MUG_H5)).expect("h5");
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), d.scale.expect("scale"));
    let gripper = capgrasp_models::Gripper::franka_panda();
    let cfg = AnalyticConfig {
        quality_samples: std::env::args()
            .nth(1)
            .map(|s| s.parse().expect("n"))
            .unwrap_or(0),
        ..AnalyticConfig::default()
    };
    let hand = HandGeometry::new(&gripper, &cfg);
    let poses: Vec<_> = d.grasps.iter().map(|g| g.isometry()).collect();
    let t = std::time::Instant::now();
    let mut n = 0;
    for p in &poses {
        let q = parry3d::math::Pose::from_parts(
            parry3d::math::Vector::new(
                p.translation.x as f32,
                p.translation.y as f32,
                p.translation.z as f32,
            ),
            {
                let q = p.rotation.quaternion();
                parry3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32)
            },
        );
        n += collision(&mesh, None, &hand, &q).is_some() as usize;
    }
    println!(
        "collision: {:.1} us/grasp ({n} collide)",
        t.elapsed().as_secs_f64() * 1e6 / poses.len() as f64
    );
    let t = std::time::Instant::now();
    for p in &poses {
        std::hint::black_box(analyze(&mesh, None, &hand, &cfg, p, 0));
    }
    println!(
        "analyze (no quality): {:.1} us/grasp",
        t.elapsed().as_secs_f64() * 1e6 / poses.len() as f64
    );
}
