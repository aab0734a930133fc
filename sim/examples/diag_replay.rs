//! Diagnostics: the physics replay of one ACRONYM grasp, printed frame by frame
//! (object centre and finger positions in the hand frame).
//!
//! `cargo run --release -p capgrasp-sim --example diag_replay mug|table INDEX [CONFIG.json]`
#[path = "../tests/common/mod.rs"]
mod common;

use capgrasp_sim::EvalConfig;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

fn iso(p: &capgrasp_sim::physics::PoseRecord) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.p[0], p.p[1], p.p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(p.q[0], p.q[1], p.q[2], p.q[3])),
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (obj, h5) = if args[1] == "mug" {
        (common::MUG_OBJ, common::MUG_H5)
    } else {
        (common::TABLE_OBJ, common::TABLE_H5)
    };
    let i: usize = args[2].parse().unwrap();
    let cfg: EvalConfig = match args.get(3) {
        Some(p) => serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap(),
        None => EvalConfig::default(),
    };
    let d = capgrasp_sim::acronym::read(&common::data(h5)).unwrap();
    let mesh = common::load_obj(&common::data(obj), d.scale.unwrap());
    let r = capgrasp_sim::evaluate::replay(&mesh, None, &d.grasps[i], &cfg).unwrap();
    println!(
        "verdict {:?} width {:.4} motion {:?}",
        r.verdict, r.closing_width, r.motion
    );
    let com = mesh.mass_properties(150.0).unwrap().local_com;
    for f in &r.trajectory.unwrap().frames {
        let hand = iso(&f.hand);
        let o = iso(&f.object) * Point3::new(com.x as f64, com.y as f64, com.z as f64);
        let o = hand.inverse_transform_point(&o);
        let fx: Vec<f64> = f
            .fingers
            .iter()
            .map(|p| {
                hand.inverse_transform_point(&iso(p).translation.vector.into())
                    .x
            })
            .collect();
        println!(
            "t {:.3} {:?} com_hand ({:.4} {:.4} {:.4}) fingers {:.4} {:.4}",
            f.t, f.phase, o.x, o.y, o.z, fx[0], fx[1]
        );
    }
}
