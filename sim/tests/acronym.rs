//! ACRONYM files: reading the real ones, writing the layout and reading it back, and
//! checking the gripper-frame convention against the data.

mod common;

use capgrasp_models::task::Silent;
use capgrasp_sim::acronym::{self, AcronymGrasps};
use capgrasp_sim::config::Stage;
use capgrasp_sim::{EvalConfig, Verdict, evaluate};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

#[test]
fn reads_the_example_files() {
    for (h5, positive, scale) in [
        (common::MUG_H5, 0.645, 0.0002682457830986903),
        (common::TABLE_H5, 0.78, 0.009700376721042367),
    ] {
        let d = acronym::read(&common::data(h5)).unwrap();
        assert_eq!(d.grasps.len(), 2000);
        let labels = d.labels.unwrap();
        let frac = labels.iter().filter(|l| **l).count() as f64 / 2000.0;
        assert!((frac - positive).abs() < 0.01, "{h5}: {frac}");
        let s = d.scale.unwrap();
        assert!((s - scale).abs() < 1e-6 * scale, "{h5}: scale {s}");
        assert!(d.object_file.unwrap().ends_with(".obj"));
    }
}

#[test]
fn write_then_read_round_trip() {
    let d = acronym::read(&common::data(common::MUG_H5)).unwrap();
    let small = AcronymGrasps {
        grasps: d.grasps[..5].to_vec(),
        labels: Some(d.labels.as_ref().unwrap()[..5].to_vec()),
        object_file: Some("meshes/Mug/x.obj".into()),
        scale: Some(0.5),
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("small.h5");
    acronym::write(&path, &small).unwrap();
    let back = acronym::read(&path).unwrap();
    assert_eq!(back.labels, small.labels);
    assert_eq!(back.object_file, small.object_file);
    assert_eq!(back.scale, small.scale);
    for (a, b) in back.grasps.iter().zip(&small.grasps) {
        assert!((a.position - b.position).norm() < 1e-12);
        assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
    }
    assert!(acronym::read(&dir.path().join("missing.h5")).is_err());
    std::fs::write(dir.path().join("junk.h5"), b"not hdf5").unwrap();
    assert!(acronym::read(&dir.path().join("junk.h5")).is_err());
}

/// With the identity transform the positive grasps close on the mug from both sides;
/// a frame rotated a quarter turn about the approach (fingers along y) mostly does not.
#[test]
fn acronym_frame_is_capgrasp_frame() {
    let d = acronym::read(&common::data(common::MUG_H5)).unwrap();
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), d.scale.unwrap());
    let labels = d.labels.unwrap();
    let positives: Vec<_> = d
        .grasps
        .iter()
        .zip(&labels)
        .filter(|(_, l)| **l)
        .map(|(g, _)| *g)
        .take(300)
        .collect();
    let mut cfg = EvalConfig {
        stage: Stage::Analytic,
        ..EvalConfig::default()
    };
    // Only the geometry of closing matters here, not the clearance rule.
    cfg.analytic.min_pad_clearance = 0.0;
    let closes = |grasps: &[capgrasp_models::Grasp]| {
        let out = evaluate(&mesh, grasps, &cfg, &Silent).unwrap();
        out.iter()
            .filter(|o| matches!(o.verdict, Verdict::ForceClosure | Verdict::NoForceClosure))
            .count() as f64
            / grasps.len() as f64
    };
    let quarter = Isometry3::from_parts(
        Default::default(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    );
    let rotated: Vec<_> = positives
        .iter()
        .map(|g| g.transformed_by(&Isometry3::identity()))
        .map(|g| capgrasp_models::Grasp::from_isometry(&(g.isometry() * quarter)))
        .collect();
    let identity = closes(&positives);
    let other = closes(&rotated);
    assert!(identity > 0.9, "identity frame: {identity}");
    assert!(
        other < identity - 0.2,
        "quarter-turn frame: {other} vs {identity}"
    );
}

/// parry's VHACD panics inside its convex hull on ACRONYM's mug at voxel resolution
/// 160 ("exiting an unfinished work"): the evaluation must not go down with it; the
/// pieces fall back to a slightly coarser decomposition (140 voxels).
#[test]
fn failed_decomposition_falls_back_to_a_coarser_one() {
    let d = acronym::read(&common::data(common::MUG_H5)).unwrap();
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), d.scale.unwrap());
    let pieces = mesh.convex_pieces_at(160);
    assert!(!pieces.is_empty());
    let coarse = mesh.convex_pieces_at(140);
    assert_eq!(pieces.len(), coarse.len());
    let volume = |p: &capgrasp_sim::mesh::ConvexPieces| -> f32 {
        p.iter().map(|(_, s)| s.mass_properties(1.0).mass()).sum()
    };
    assert_eq!(volume(&pieces), volume(&coarse));
    // Cached per resolution: the same shared pieces again.
    assert!(std::sync::Arc::ptr_eq(&pieces, &mesh.convex_pieces_at(160)));
}

/// The agreement report runs physics for every closing grasp (to report the stage)
/// but its combined outcome follows the config's gate on the friction test.
#[test]
fn agreement_combined_outcome_follows_the_friction_gate() {
    let mut d = acronym::read(&common::data(common::MUG_H5)).unwrap();
    let mesh = common::load_obj(&common::data(common::MUG_OBJ), d.scale.unwrap());
    d.grasps.truncate(40);
    d.labels.as_mut().unwrap().truncate(40);
    let cfg = EvalConfig {
        physics_needs_friction: true,
        ..EvalConfig::default()
    };
    let (outcomes, agreement) =
        capgrasp_sim::agreement::acronym_agreement(&mesh, &d, &cfg, &Silent).unwrap();
    assert!(agreement.physics.is_some());
    let mut gated = 0;
    for o in &outcomes {
        assert_eq!(
            o.success,
            o.analytic_success && o.physics_success == Some(true),
            "{o:?}"
        );
        if !o.analytic_success && o.physics_success.is_some() {
            gated += 1;
            assert_eq!(o.verdict, Verdict::NoForceClosure);
        }
    }
    assert!(gated > 0, "some closing grasps fail the friction test");
}
