//! Diagnostics: one CSV line per ACRONYM grasp with the analytic stage's data (verdict,
//! contacts, closing width, mu, quality), the grasp's geometry relative to the
//! object's centre of mass, and FleX's label and object motions, for offline analysis.
//!
//! `cargo run --release -p capgrasp-sim --example dump_analytic [CONFIG.json] > grasps.csv`

#[path = "../tests/common/mod.rs"]
mod common;

use capgrasp_sim::EvalConfig;
use capgrasp_sim::analytic::{AnalyticVerdict, HandGeometry, analyze};
use nalgebra::{Point3, Vector3};

fn flex(path: &std::path::Path, name: &str) -> Vec<f64> {
    let f = hdf5_pure::File::open(path).expect("h5");
    f.dataset(&format!("grasps/qualities/flex/{name}"))
        .and_then(|d| d.read_f64())
        .unwrap_or_default()
}

fn main() {
    let cfg: EvalConfig = match std::env::args().nth(1).filter(|a| a.as_str() != "-") {
        Some(p) => {
            serde_json::from_str(&std::fs::read_to_string(p).expect("config")).expect("json")
        }
        None => EvalConfig::default(),
    };
    println!(
        "obj,i,label,verdict,width,mu,quality,rays_p,rays_m,cx,cy,cz,ax,ay,az,bx,by,bz,\
         px,py,pz,mx,my,mz,npx,npy,npz,nmx,nmy,nmz,com_line,com_ap,com_y,mass,\
         fl_close_lin,fl_close_ang,fl_shake_lin,fl_shake_ang,holding"
    );
    for (name, obj, h5) in [
        ("mug", common::MUG_OBJ, common::MUG_H5),
        ("table", common::TABLE_OBJ, common::TABLE_H5),
    ] {
        let path = common::data(h5);
        let d = capgrasp_sim::acronym::read(&path).expect("h5");
        let mesh = common::load_obj(&common::data(obj), d.scale.expect("scale"));
        let mp = mesh.mass_properties(150.0).expect("closed mesh");
        let com = Point3::new(
            mp.local_com.x as f64,
            mp.local_com.y as f64,
            mp.local_com.z as f64,
        );
        let labels = d.labels.expect("labels");
        let motions: Vec<Vec<f64>> = [
            "object_motion_during_closing_linear",
            "object_motion_during_closing_angular",
            "object_motion_during_shaking_linear",
            "object_motion_during_shaking_angular",
        ]
        .iter()
        .map(|n| flex(&path, n))
        .collect();
        let hand = HandGeometry::new(&cfg.gripper, &cfg.analytic);
        for (i, (g, l)) in d.grasps.iter().zip(&labels).enumerate() {
            let iso = g.isometry();
            let a = analyze(
                &mesh,
                None,
                &hand,
                &cfg.analytic,
                &iso,
                capgrasp_sim::evaluate::grasp_seed(cfg.seed, i),
            );
            let holding = a.holding_copies;
            let verdict = match a.verdict {
                AnalyticVerdict::Collision { part, .. } => format!("coll_{part:?}"),
                v => format!("{v:?}"),
            };
            let c = iso * cfg.gripper.grasp_center();
            let (ap, cl) = (g.approach().into_inner(), g.closing_axis().into_inner());
            let (p, m, np, nm) = match a.contacts.as_slice() {
                [p, m] => (
                    Point3::from(p.point),
                    Point3::from(m.point),
                    Vector3::from(p.normal),
                    Vector3::from(m.normal),
                ),
                _ => (c, c, Vector3::zeros(), Vector3::zeros()),
            };
            let rays = |k: usize| a.contacts.get(k).map(|c| c.rays).unwrap_or(0);
            // Centre of mass relative to the line between the contacts.
            let mid = Point3::from((p.coords + m.coords) / 2.0);
            let r = com - mid;
            let line = r - cl * r.dot(&cl);
            let yax = ap.cross(&cl);
            let mo = |k: usize| motions[k].get(i).copied().unwrap_or(f64::NAN);
            println!(
                "{name},{i},{},{verdict},{:.5},{:.4},{:.4},{},{},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},\
                 {:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{holding}",
                *l as u8,
                a.closing_width.unwrap_or(-1.0),
                a.min_mu.unwrap_or(99.0).min(99.0),
                a.quality,
                rays(0),
                rays(1),
                c.x,
                c.y,
                c.z,
                ap.x,
                ap.y,
                ap.z,
                cl.x,
                cl.y,
                cl.z,
                p.x,
                p.y,
                p.z,
                m.x,
                m.y,
                m.z,
                np.x,
                np.y,
                np.z,
                nm.x,
                nm.y,
                nm.z,
                line.norm(),
                line.dot(&ap),
                line.dot(&yax),
                mp.mass(),
                mo(0),
                mo(1),
                mo(2),
                mo(3)
            );
        }
    }
}
