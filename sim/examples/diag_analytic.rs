//! Diagnostics: analytic verdicts (with the colliding part) against ACRONYM labels.

#[path = "../tests/common/mod.rs"]
mod common;

use capgrasp_sim::EvalConfig;
use capgrasp_sim::analytic::{AnalyticVerdict, HandGeometry, analyze};

fn main() {
    let cfg = EvalConfig::default();
    for (obj, h5) in [
        (common::MUG_OBJ, common::MUG_H5),
        (common::TABLE_OBJ, common::TABLE_H5),
    ] {
        let d = capgrasp_sim::acronym::read(&common::data(h5)).expect("h5");
        let mesh = common::load_obj(&common::data(obj), d.scale.expect("scale"));
        let labels = d.labels.expect("labels");
        let hand = HandGeometry::new(&cfg.gripper, &cfg.analytic);
        let mut counts = std::collections::BTreeMap::new();
        let mut wide = EvalConfig::default();
        wide.analytic.min_pad_clearance = 0.0;
        let mut bins = std::collections::BTreeMap::new();
        for (i, (g, l)) in d.grasps.iter().zip(&labels).enumerate() {
            let a = analyze(&mesh, None, &hand, &cfg.analytic, &g.isometry(), i as u64);
            let key = match a.verdict {
                AnalyticVerdict::Collision { part, .. } => format!("collision {part:?}"),
                v => format!("{v:?}"),
            };
            *counts.entry((key, *l)).or_insert(0usize) += 1;
            let b = analyze(&mesh, None, &hand, &wide.analytic, &g.isometry(), i as u64);
            if let Some(w) = b.closing_width {
                let c = g.isometry() * cfg.gripper.grasp_center();
                let (ap, cl) = (g.approach(), g.closing_axis());
                let rays: Vec<usize> = b.contacts.iter().map(|c| c.rays).collect();
                let pts: Vec<String> = b
                    .contacts
                    .iter()
                    .map(|c| format!("{:.4},{:.4},{:.4}", c.point[0], c.point[1], c.point[2]))
                    .collect();
                eprintln!(
                    "{},{},{i},{w:.4},{:.3},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{},{}",
                    obj.len(),
                    *l as u8,
                    b.min_mu.unwrap_or(9.0).min(9.0),
                    c.x,
                    c.y,
                    c.z,
                    ap.x,
                    ap.y,
                    ap.z,
                    cl.x,
                    cl.y,
                    cl.z,
                    rays[0],
                    rays[1],
                    pts.join(",")
                );
                let mu = b.min_mu.unwrap_or(9.0).min(9.0);
                let e = bins
                    .entry(((w * 1000.0) as i64 / 4 * 4, *l))
                    .or_insert((0usize, 0.0));
                e.0 += 1;
                e.1 += mu;
            }
        }
        let (lo, hi) = mesh.bounds();
        println!("{obj} bounds {lo:?} {hi:?}");
        for ((w, l), (n, mu)) in &bins {
            println!(
                "  width {w} mm label {l}: {n} mean mu {:.2}",
                mu / *n as f64
            );
        }
        for (k, v) in counts {
            println!("  {k:?}: {v}");
        }
    }
}
