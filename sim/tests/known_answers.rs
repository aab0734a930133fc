//! Hand-built cases with known answers.

use capgrasp_models::Grasp;
use capgrasp_models::task::Silent;
use capgrasp_sim::config::Stage;
use capgrasp_sim::{EvalConfig, ObjectMesh, Verdict, evaluate};
use nalgebra::{Point3, UnitQuaternion, Vector3};

/// A grasp whose pads' centre sits at `center`, approaching along `approach` with the
/// fingers opening along `closing`.
fn grasp_at(center: Vector3<f64>, approach: Vector3<f64>, closing: Vector3<f64>) -> Grasp {
    let z = approach.normalize();
    let x = (closing - z * closing.dot(&z)).normalize();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    let q = UnitQuaternion::from_rotation_matrix(&r);
    let pad_center = 0.5 * (0.0753 + 0.1122);
    Grasp::new(q, center - z * pad_center)
}

fn top_down(center: Vector3<f64>) -> Grasp {
    grasp_at(center, -Vector3::z(), Vector3::x())
}

fn config(stage: Stage) -> EvalConfig {
    EvalConfig {
        stage,
        ..EvalConfig::default()
    }
}

fn small_box() -> ObjectMesh {
    ObjectMesh::cuboid(Point3::origin(), Vector3::new(0.025, 0.025, 0.025)).unwrap()
}

#[test]
fn box_grasped_across_faces_succeeds_in_both_stages() {
    let obj = small_box();
    let g = top_down(Vector3::zeros());
    let out = evaluate(&obj, &[g], &config(Stage::Both), &Silent).unwrap();
    let o = &out[0];
    assert!(o.analytic_success, "{o:?}");
    assert!(o.min_mu.unwrap() < 0.05, "{o:?}");
    assert!((o.contacts.len()) == 2);
    assert_eq!(o.physics_success, Some(true), "{o:?}");
    assert!(o.success);
    assert_eq!(o.verdict, Verdict::Held);
    let w = o.closing_width.unwrap();
    assert!((w - 0.05).abs() < 0.004, "closing width {w}");
}

#[test]
fn grasp_in_air_closes_on_nothing() {
    let obj = small_box();
    let g = top_down(Vector3::new(0.3, 0.0, 0.0));
    let out = evaluate(&obj, &[g], &config(Stage::Both), &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::Empty);
    assert!(!out[0].success);
    assert_eq!(out[0].physics_success, None, "physics must be skipped");
}

#[test]
fn grasp_through_the_object_collides() {
    // Pads' centre 6 cm below the box centre: the palm passes through the box.
    let obj = small_box();
    let g = top_down(Vector3::new(0.0, 0.0, -0.06));
    let out = evaluate(&obj, &[g], &config(Stage::Both), &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::Collision, "{:?}", out[0]);
    assert!(out[0].collided());
    // A finger wholly inside a big box touches no surface: containment catches it.
    let big = ObjectMesh::cuboid(Point3::origin(), Vector3::new(0.2, 0.2, 0.2)).unwrap();
    let inside = top_down(Vector3::new(0.0, 0.0, 0.0));
    let out = evaluate(&big, &[inside], &config(Stage::Analytic), &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::Collision);
}

#[test]
fn sphere_pinched_off_centre_fails_at_low_mu() {
    let r = 0.025;
    let obj = ObjectMesh::sphere(Point3::origin(), r, 32, 48).unwrap();
    // Pads shifted 2 cm sideways (along their width): the first contact is at the pad
    // edge nearest the centre, where the normal tilts ~25 degrees or more.
    let off = top_down(Vector3::new(0.0, 0.02, 0.0));
    let centred = top_down(Vector3::zeros());
    let mut cfg = config(Stage::Analytic);
    cfg.analytic.friction = 0.3;
    let out = evaluate(&obj, &[off, centred], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::NoForceClosure, "{:?}", out[0]);
    let mu = out[0].min_mu.unwrap();
    assert!(mu > 0.35 && mu < 1.2, "min mu {mu}");
    assert_eq!(
        out[0].min_mu_grid,
        Some(
            cfg.analytic
                .mu_sweep
                .iter()
                .copied()
                .find(|m| *m >= mu)
                .unwrap()
        )
    );
    assert!(out[1].analytic_success, "{:?}", out[1]);
    assert!(out[1].quality > out[0].quality);
    cfg.analytic.friction = 1.2;
    let out = evaluate(&obj, &[off], &cfg, &Silent).unwrap();
    assert!(out[0].analytic_success);
}

#[test]
fn heavy_object_slips_at_low_grip_force() {
    // A 5 cm box of 4000 kg/m^3 (0.5 kg) held across its faces while gravity pulls it
    // along the pads.
    let obj = small_box();
    let g = grasp_at(Vector3::zeros(), Vector3::x(), Vector3::y());
    let mut cfg = config(Stage::Physics);
    cfg.physics.density = 4000.0;
    cfg.physics.friction = 0.5;
    cfg.physics.grip_force = 1.0;
    let weak = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert!(!weak[0].success, "{:?}", weak[0]);
    cfg.physics.grip_force = 70.0;
    let strong = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert!(strong[0].success, "{:?}", strong[0]);
}

#[test]
fn object_filling_the_opening_needs_flat_contact_on_both_pads() {
    // 77 mm across the pads, which travel 1.5 mm each (under the 4 mm clearance): a box
    // face-on lies flat on both pads; the same box turned 45 degrees about the approach
    // touches them with an edge.
    let (v, t) =
        capgrasp_sim::mesh::box_triangles(Point3::origin(), Vector3::new(0.0385, 0.02, 0.015));
    let flat = ObjectMesh::new(v, t).unwrap();
    let a = 0.0385 / 2f64.sqrt();
    let (v, t) = capgrasp_sim::mesh::box_triangles(Point3::origin(), Vector3::new(a, a, 0.015));
    let turn =
        nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_4);
    let edge = ObjectMesh::new(v.iter().map(|p| turn * p).collect(), t).unwrap();
    let g = top_down(Vector3::zeros());
    let cfg = config(Stage::Analytic);
    let out = evaluate(&flat, &[g], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::ForceClosure, "{:?}", out[0]);
    let out = evaluate(&edge, &[g], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::Collision, "{:?}", out[0]);
    // Turning the exception off makes the flat box a collision too.
    let mut strict = cfg.clone();
    strict.analytic.filled_opening_min_patch = 2.0;
    let out = evaluate(&flat, &[g], &strict, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::Collision);
}

#[test]
fn finger_tip_clears_what_the_finger_box_would_hit() {
    use capgrasp_sim::analytic::{HandGeometry, collision};
    // A small cube just outside the +x finger near its tip (hand frame x 0.058..0.064,
    // z 0.106..0.112), where the finger box reaches x 0.066 but the real finger narrows
    // to ~0.055: a collision for boxes, none for ACRONYM's collision mesh.
    let center = Point3::new(0.061, 0.0, 0.109);
    let cube = ObjectMesh::cuboid(center, Vector3::new(0.003, 0.003, 0.003)).unwrap();
    let mut cfg = config(Stage::Analytic);
    let at = parry3d::math::Pose::IDENTITY;
    let mesh_hand = HandGeometry::new(&cfg.gripper, &cfg.analytic);
    assert_eq!(collision(&cube, None, &mesh_hand, &at), None);
    cfg.analytic.gripper_shape = capgrasp_sim::config::GripperShape::Boxes;
    let box_hand = HandGeometry::new(&cfg.gripper, &cfg.analytic);
    assert!(collision(&cube, None, &box_hand, &at).is_some());
}

#[test]
fn box_is_held_with_either_object_shape() {
    let obj = small_box();
    let g = top_down(Vector3::zeros());
    for shape in [
        capgrasp_sim::config::ObjectShape::ConvexPieces,
        capgrasp_sim::config::ObjectShape::LocalTrimesh,
    ] {
        let mut cfg = config(Stage::Both);
        cfg.physics.object_shape = shape;
        let out = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
        assert_eq!(out[0].verdict, Verdict::Held, "{shape:?}: {:?}", out[0]);
    }
}

#[test]
fn table_under_the_object_blocks_low_grasps_only() {
    use capgrasp_sim::Environment;
    use capgrasp_sim::evaluate::evaluate_in;
    // The small box stands on a table (top face at z = -0.025).
    let obj = small_box();
    let table = Environment::table(-0.025, 0.3).unwrap();
    let high = top_down(Vector3::zeros());
    let low = top_down(Vector3::new(0.0, 0.0, -0.015));
    let out = evaluate_in(
        &obj,
        Some(&table),
        &[high, low],
        &config(Stage::Both),
        &Silent,
    )
    .unwrap();
    assert_eq!(out[0].verdict, Verdict::Held, "{:?}", out[0]);
    assert_eq!(out[1].verdict, Verdict::Collision, "{:?}", out[1]);
}

#[test]
fn flat_lying_exception_needs_the_patch_across_the_middle_of_the_pads() {
    // 77 mm across the pads (1.5 mm travel each), 12 mm wide along the pads' width:
    // centred, it lies across the middle three ray columns; moved 7 mm along the pads'
    // width it lies on their edge half (two columns), where the open fingers' edges
    // push an object that fills the opening out.
    let half = Vector3::new(0.0385, 0.006, 0.015);
    let centred = ObjectMesh::cuboid(Point3::origin(), half).unwrap();
    let aside = ObjectMesh::cuboid(Point3::new(0.0, 0.007, 0.0), half).unwrap();
    let g = top_down(Vector3::zeros());
    let cfg = config(Stage::Analytic);
    let out = evaluate(&centred, &[g], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::ForceClosure, "{:?}", out[0]);
    let out = evaluate(&aside, &[g], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::Collision, "{:?}", out[0]);
    assert!(out[0].contacts.is_empty());
    // Allowing any offset keeps the flat-lying exception for it.
    let mut loose = cfg.clone();
    loose.analytic.filled_opening_max_offset = 0.0105;
    let out = evaluate(&aside, &[g], &loose, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::ForceClosure, "{:?}", out[0]);
}

#[test]
fn contacts_that_just_miss_the_friction_cone_settle() {
    // The sphere pinched 2 cm off-centre needs mu ~0.46 at its nominal contacts. Hand
    // poses 2 mm / 3 degrees away need a little more or less: at a friction just under
    // the nominal need some copies hold (the object settles), far under it none do.
    let obj = ObjectMesh::sphere(Point3::origin(), 0.025, 32, 48).unwrap();
    let g = top_down(Vector3::new(0.0, 0.02, 0.0));
    let mut cfg = config(Stage::Analytic);
    cfg.analytic.quality_samples = 32;
    cfg.analytic.settle_min_fraction = 2.0;
    let nominal = evaluate(&obj, &[g], &cfg, &Silent).unwrap()[0]
        .min_mu
        .unwrap();
    cfg.analytic.friction = 0.9 * nominal;
    let off = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert_eq!(off[0].verdict, Verdict::NoForceClosure, "{:?}", off[0]);
    // One holding copy in 32 is enough here.
    cfg.analytic.settle_min_fraction = 1.0 / 32.0;
    let near = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert_eq!(near[0].verdict, Verdict::ForceClosure, "{:?}", near[0]);
    assert!(near[0].analytic_success);
    cfg.analytic.friction = 0.5 * nominal;
    let far = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert_eq!(far[0].verdict, Verdict::NoForceClosure, "{:?}", far[0]);
}

#[test]
fn pad_slides_past_a_face_almost_parallel_to_its_motion() {
    // A 4 cm box with a thin fin in front of its +x face, tilted 10 degrees from the
    // closing axis: the upper rays of the +x pad meet the fin's face first (normal 80
    // degrees from the axis, min mu 5.7), the rest the box's face. The pad slides along
    // the fin and presses on the box's face.
    let (mut v, mut t) =
        capgrasp_sim::mesh::box_triangles(Point3::origin(), Vector3::new(0.02, 0.02, 0.02));
    let (fv, ft) =
        capgrasp_sim::mesh::box_triangles(Point3::origin(), Vector3::new(0.007, 0.012, 0.0005));
    let tilt = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), 10f64.to_radians());
    let base = v.len() as u32;
    v.extend(
        fv.iter()
            .map(|p| tilt * p + Vector3::new(0.026, 0.0, 0.0131)),
    );
    t.extend(ft.iter().map(|tri| tri.map(|i| i + base)));
    let obj = ObjectMesh::new(v, t).unwrap();
    let g = top_down(Vector3::zeros());
    let mut cfg = config(Stage::Analytic);
    cfg.analytic.settle_min_fraction = 2.0;
    // The grazing rule alone (the pressable-majority rule would also let it pass).
    cfg.analytic.min_pressable_fraction = 2.0;
    let out = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::ForceClosure, "{:?}", out[0]);
    assert!(out[0].min_mu.unwrap() < 0.05, "{:?}", out[0]);
    let w = out[0].closing_width.unwrap();
    assert!((w - 0.04).abs() < 0.002, "closing width {w}");
    // Keeping every hit, the fin stops the pad.
    cfg.analytic.grazing_angle_deg = 90.0;
    let out = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::NoForceClosure, "{:?}", out[0]);
    assert!(out[0].min_mu.unwrap() > 3.0, "{:?}", out[0]);
}

#[test]
fn light_plate_met_off_centre_is_pushed_not_flung() {
    // A 13 g plate, 3 mm thick (a mug's wall), 15 mm off the grasp centre: the +x pad
    // reaches it first and must push it to the other pad, not throw it (FleX's free
    // object is barely pushed; with too few solver substeps the first pad's impact
    // flung such objects out of the hand).
    let offset = 0.015;
    let plate = ObjectMesh::cuboid(
        Point3::new(offset, 0.0, 0.0),
        Vector3::new(0.0015, 0.03, 0.02),
    )
    .unwrap();
    let mut cfg = config(Stage::Physics);
    cfg.physics.density = 0.013 / (0.003 * 0.06 * 0.04);
    let out = evaluate(&plate, &[top_down(Vector3::zeros())], &cfg, &Silent).unwrap();
    let o = &out[0];
    assert_eq!(o.verdict, Verdict::Held, "{o:?}");
    let moved = o.object_motion.unwrap().closing_linear;
    assert!(moved < offset + 0.005, "pushed {moved} m while closing");
    let w = o.closing_width.unwrap();
    assert!((w - 0.003).abs() < 0.002, "closing width {w}");
}

#[test]
fn pad_settles_off_a_steep_edge_onto_the_face_it_mostly_meets() {
    // A 4 cm box with a thin plate in front of its +x face, tilted 30 degrees from the
    // closing axis: its face (normal 60 degrees from the axis, min mu 1.73, outside
    // the friction cone at mu 1 and not grazing) is what the +x pad meets first, over
    // one or two of the pad's nine rows; the other rows meet the box's face. The free
    // object turns off the edge and the pad presses on the face.
    let (mut v, mut t) =
        capgrasp_sim::mesh::box_triangles(Point3::origin(), Vector3::new(0.02, 0.02, 0.02));
    let (fv, ft) =
        capgrasp_sim::mesh::box_triangles(Point3::origin(), Vector3::new(0.006, 0.012, 0.0005));
    let tilt = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), -30f64.to_radians());
    let base = v.len() as u32;
    v.extend(fv.iter().map(|p| tilt * p + Vector3::new(0.0265, 0.0, 0.0)));
    t.extend(ft.iter().map(|tri| tri.map(|i| i + base)));
    let obj = ObjectMesh::new(v, t).unwrap();
    let g = top_down(Vector3::zeros());
    let mut cfg = config(Stage::Analytic);
    cfg.analytic.settle_min_fraction = 2.0;
    assert!(cfg.analytic.min_pressable_fraction <= 0.8);
    let out = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
    assert_eq!(out[0].verdict, Verdict::ForceClosure, "{:?}", out[0]);
    assert!(out[0].min_mu.unwrap() < 0.05, "{:?}", out[0]);
    let w = out[0].closing_width.unwrap();
    assert!((w - 0.04).abs() < 0.002, "closing width {w}");
    // With the rule off, or asking for more than the pad's share of pressable hits,
    // the plate's edge stops the pad and the contact is outside the friction cone.
    for fraction in [2.0, 0.95] {
        cfg.analytic.min_pressable_fraction = fraction;
        let out = evaluate(&obj, &[g], &cfg, &Silent).unwrap();
        assert_eq!(out[0].verdict, Verdict::NoForceClosure, "{:?}", out[0]);
        let mu = out[0].min_mu.unwrap();
        assert!(mu > 1.2 && mu < 2.5, "{:?}", out[0]);
    }
}
