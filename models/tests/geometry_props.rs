//! Property tests for the approach-space transform, cones and control points.

use capgrasp_models::geometry::frames;
use capgrasp_models::{ApproachSpace, Cone, Grasp, PANDA_CONTROL_POINTS, control_points};
use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn unit_vector() -> impl Strategy<Value = Unit<Vector3<f64>>> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_filter("non-zero", |(x, y, z)| x * x + y * y + z * z > 1e-6)
        .prop_map(|(x, y, z)| Unit::new_normalize(Vector3::new(x, y, z)))
}

/// Unit vectors including the exact poles, where the transform is special.
fn axis() -> impl Strategy<Value = Unit<Vector3<f64>>> {
    prop_oneof![
        8 => unit_vector(),
        1 => Just(Vector3::y_axis()),
        1 => Just(-Vector3::y_axis()),
        1 => (-1e-9f64..1e-9).prop_map(|e| Unit::new_normalize(Vector3::new(e, 1.0, -e))),
    ]
}

fn grasp() -> impl Strategy<Value = Grasp> {
    (
        unit_vector(),
        -3.1f64..3.1,
        -1.0f64..1.0,
        -1.0f64..1.0,
        -1.0f64..1.0,
    )
        .prop_map(|(ax, ang, x, y, z)| {
            Grasp::new(
                UnitQuaternion::from_axis_angle(&ax, ang),
                Vector3::new(x, y, z),
            )
        })
}

proptest! {
    #[test]
    fn maps_axis_to_minus_y(v in axis()) {
        let s = ApproachSpace::new(&v);
        let mapped = s.vector_to_approach(&v);
        prop_assert!((mapped + Vector3::y()).norm() < 1e-6, "{mapped:?}");
    }

    #[test]
    fn is_a_proper_rotation(v in axis()) {
        let m = *ApproachSpace::new(&v).rotation().matrix();
        prop_assert!(m.iter().all(|x| x.is_finite()));
        prop_assert!((m.transpose() * m - nalgebra::Matrix3::identity()).abs().max() < 1e-9);
        prop_assert!((m.determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn grasps_round_trip(v in axis(), g in grasp()) {
        let s = ApproachSpace::new(&v);
        let back = s.grasp_from_approach(&s.grasp_to_approach(&g));
        prop_assert!((back.position - g.position).norm() < 1e-9);
        prop_assert!(back.rotation.angle_to(&g.rotation) < 1e-6);
    }

    #[test]
    fn clouds_round_trip(v in axis(), pts in prop::collection::vec((-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0), 1..50)) {
        let s = ApproachSpace::new(&v);
        let orig: Vec<Point3<f32>> = pts.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
        let mut cloud = orig.clone();
        s.points_to_approach(&mut cloud);
        s.points_from_approach(&mut cloud);
        for (a, b) in cloud.iter().zip(orig.iter()) {
            prop_assert!((a - b).norm() < 1e-5);
        }
    }

    #[test]
    fn cone_membership_is_invariant(v in axis(), d in unit_vector(), deg in 1.0f64..180.0) {
        let cone = Cone::from_degrees(v.into_inner(), deg).unwrap();
        let s = ApproachSpace::for_cone(&cone);
        let in_approach = Cone::from_degrees(-Vector3::y(), deg).unwrap();
        let angle = cone.angle_to(&d);
        // Skip directions within rounding of the boundary.
        prop_assume!((angle - cone.half_angle()).abs() > 1e-7);
        prop_assert_eq!(cone.contains(&d), in_approach.contains(&s.vector_to_approach(&d)));
    }

    #[test]
    fn control_points_move_with_the_grasp(g in grasp(), t in grasp()) {
        let moved = g.transformed_by(&t.isometry());
        let a = control_points(&moved, &PANDA_CONTROL_POINTS);
        let b = control_points(&g, &PANDA_CONTROL_POINTS).map(|p| t.isometry() * p);
        for (x, y) in a.iter().zip(b.iter()) {
            prop_assert!((x - y).norm() < 1e-9);
        }
    }

    #[test]
    fn approach_is_the_control_points_direction(g in grasp()) {
        let pts = control_points(&g, &PANDA_CONTROL_POINTS);
        let mid_tips = (pts[4].coords + pts[5].coords) / 2.0;
        let dir = (mid_tips - pts[0].coords).normalize();
        prop_assert!((dir - g.approach().into_inner()).norm() < 1e-9);
    }

    #[test]
    fn ros_and_zup_conversions_round_trip(g in grasp()) {
        let ros = frames::to_ros_xyzw(&g);
        let back = frames::from_ros_xyzw(ros, g.position_array()).unwrap();
        prop_assert!(back.rotation.angle_to(&g.rotation) < 1e-9);
        let there = frames::rotate_grasp(&frames::zup_to_yup(), &g);
        let again = frames::rotate_grasp(&frames::yup_to_zup(), &there);
        prop_assert!((again.position - g.position).norm() < 1e-9);
        prop_assert!(again.rotation.angle_to(&g.rotation) < 1e-6);
    }
}
