//! Prints a replay of a top-down grasp of a 5 cm box: `cargo run -p capgrasp-sim --example replay_box`.

use capgrasp_models::Grasp;
use capgrasp_sim::evaluate::replay;
use capgrasp_sim::{EvalConfig, ObjectMesh};
use nalgebra::{Point3, UnitQuaternion, Vector3};

fn main() {
    let obj = ObjectMesh::cuboid(Point3::origin(), Vector3::new(0.025, 0.025, 0.025)).expect("box");
    let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let g = Grasp::new(q, Vector3::new(0.0, 0.0, 0.09375));
    let cfg: EvalConfig = match std::env::args().nth(1) {
        Some(p) => {
            serde_json::from_str(&std::fs::read_to_string(p).expect("config")).expect("json")
        }
        None => EvalConfig::default(),
    };
    println!("pieces: {}", obj.convex_pieces().len());
    let r = replay(&obj, None, &g, &cfg).expect("replay");
    for f in r
        .trajectory
        .as_ref()
        .expect("recorded")
        .frames
        .iter()
        .step_by(4)
    {
        println!(
            "t {:.3} {:?} finger+ {:?} finger- {:?} object {:?}",
            f.t, f.phase, f.fingers[0].p, f.fingers[1].p, f.object.p
        );
    }
    println!(
        "{:?} width {:.4} motion {:?} steps {}",
        r.verdict, r.closing_width, r.motion, r.steps
    );
}
