//! Diagnostics: every pad ray hit of every ACRONYM grasp (gripper frame), one JSON
//! object per line: `{"obj","i","label","hits":[[[t,y,z,nx,ny,nz],...],[...]]}`, for
//! prototyping closing rules offline.
//!
//! `cargo run --release -p capgrasp-sim --example dump_pad_hits [CONFIG.json] > hits.jsonl`

#[path = "../tests/common/mod.rs"]
mod common;

use capgrasp_sim::EvalConfig;
use capgrasp_sim::analytic::{HandGeometry, pad_hits};

fn main() {
    let cfg: EvalConfig = match std::env::args().nth(1).filter(|a| a.as_str() != "-") {
        Some(p) => {
            serde_json::from_str(&std::fs::read_to_string(p).expect("config")).expect("json")
        }
        None => EvalConfig::default(),
    };
    for (name, obj, h5) in [
        ("mug", common::MUG_OBJ, common::MUG_H5),
        ("table", common::TABLE_OBJ, common::TABLE_H5),
    ] {
        let d = capgrasp_sim::acronym::read(&common::data(h5)).expect("h5");
        let mesh = common::load_obj(&common::data(obj), d.scale.expect("scale"));
        let labels = d.labels.expect("labels");
        let hand = HandGeometry::new(&cfg.gripper, &cfg.analytic);
        for (i, (g, l)) in d.grasps.iter().zip(&labels).enumerate() {
            let hits = pad_hits(&mesh, &hand, &g.isometry());
            let pads: Vec<Vec<[f64; 6]>> = hits
                .iter()
                .map(|pad| {
                    pad.iter()
                        .map(|(t, p, n)| [*t, p[0], p[1], n[0], n[1], n[2]])
                        .collect()
                })
                .collect();
            println!(
                "{}",
                serde_json::json!({"obj": name, "i": i, "label": l, "hits": pads})
            );
        }
    }
}
