//! Diagnostics: VHACD convex pieces of the ACRONYM objects (count, volume, time).

#[path = "../tests/common/mod.rs"]
mod common;

use parry3d::shape::SharedShape;
use parry3d::transformation::vhacd::VHACDParameters;

fn main() {
    for (obj, h5) in [
        (common::MUG_OBJ, common::MUG_H5),
        (common::TABLE_OBJ, common::TABLE_H5),
    ] {
        let d = capgrasp_sim::acronym::read(&common::data(h5)).expect("h5");
        let mesh = common::load_obj(&common::data(obj), d.scale.expect("scale"));
        let tm = mesh.trimesh();
        let vol = parry3d::mass_properties::MassProperties::from_trimesh(
            1.0,
            tm.vertices(),
            tm.indices(),
        )
        .mass();
        println!("{obj}: mesh volume {:.3e} m^3", vol);
        let t = std::time::Instant::now();
        let res = mesh.vhacd_resolution(capgrasp_sim::mesh::DEFAULT_VHACD_VOXEL_SIZE);
        let pieces = mesh.convex_pieces();
        let v: f32 = pieces
            .iter()
            .map(|(_, s)| s.mass_properties(1.0).mass())
            .sum();
        println!(
            "  default voxel (resolution {res}): {} pieces, volume {:.3e}, {:.2} s",
            pieces.len(),
            v,
            t.elapsed().as_secs_f64()
        );
        for (res, hulls) in [(64u32, 32u32), (128, 32)] {
            let t = std::time::Instant::now();
            let p = VHACDParameters {
                resolution: res,
                max_convex_hulls: hulls,
                ..Default::default()
            };
            let s = SharedShape::convex_decomposition_with_params(tm.vertices(), tm.indices(), &p);
            let c = s.as_compound().unwrap();
            let v: f32 = c
                .shapes()
                .iter()
                .map(|(_, s)| s.mass_properties(1.0).mass())
                .sum();
            println!(
                "  res {res} hulls {hulls}: {} pieces, volume {:.3e}, {:.2} s",
                c.shapes().len(),
                v,
                t.elapsed().as_secs_f64()
            );
        }
    }
}
