//! Prints the analytic contacts of a few labelled ACRONYM mug grasps (diagnostics).

#[path = "../tests/common/mod.rs"]
mod common;

use capgrasp_models::task::Silent;
use capgrasp_sim::config::Stage;
use capgrasp_sim::{EvalConfig, evaluate};

fn main() {
    let d = capgrasp_sim::acronym::read(&common::data(common::MUG_H5)).expect("h5");
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), d.scale.expect("scale"));
    let labels = d.labels.expect("labels");
    let cfg = EvalConfig {
        stage: Stage::Both,
        ..EvalConfig::default()
    };
    println!("pieces {}", mesh.convex_pieces().len());
    let picked: Vec<usize> = (0..2000).filter(|i| labels[*i]).take(40).collect();
    let grasps: Vec<_> = picked.iter().map(|i| d.grasps[*i]).collect();
    let out = evaluate(&mesh, &grasps, &cfg, &Silent).expect("eval");
    for (g, o) in grasps
        .iter()
        .zip(&out)
        .filter(|(_, o)| o.verdict == capgrasp_sim::Verdict::NoGrip)
        .take(5)
    {
        let r = capgrasp_sim::evaluate::replay(&mesh, None, g, &cfg).expect("replay");
        println!(
            "replay {:?} width {} motion {:?}",
            r.verdict, r.closing_width, r.motion
        );
        println!(
            "grasp p {:?} x {:?} z {:?}",
            g.position.as_slice(),
            g.closing_axis().as_slice(),
            g.approach().as_slice()
        );
        println!(
            "  {:?} width {:?} mu {:?}",
            o.verdict, o.closing_width, o.min_mu
        );
        for c in &o.contacts {
            println!(
                "  side {} p {:?} n {:?} rays {}",
                c.side, c.point, c.normal, c.rays
            );
        }
    }
}
