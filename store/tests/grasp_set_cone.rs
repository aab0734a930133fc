//! A grasp set keeps the cone it was sampled for: editing or deleting its constraint
//! afterwards changes neither its grasps' in-cone flags nor the dashboards' alpha, and a
//! filter baseline's kept ratio is the one its method reported.

use capgrasp_models::{Cone, Grasp};
use capgrasp_store::PageRequest;
use capgrasp_store::constraints::{self, ConstraintUpdate, Frame, NewConstraint};
use capgrasp_store::dashboards::{self, SetMetricFilter, SetRunFilter};
use capgrasp_store::grasp_sets::{self, ConeSnapshot, NewGrasp, NewGraspSet};
use capgrasp_store::objects::{self, BoundingBox, NewObject};
use capgrasp_store::{Db, Scope};

const ALL: Scope = Scope {
    user_id: 0,
    all_projects: true,
};
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::json;

struct Fixture {
    db: Db,
    _tmp: tempfile::TempDir,
    user: i64,
    project: i64,
    object: i64,
}

async fn fixture() -> Fixture {
    let tmp = tempfile::tempdir().unwrap();
    let db = capgrasp_store::connect(&format!("sqlite://{}", tmp.path().join("t.db").display()))
        .await
        .unwrap();
    let user = capgrasp_store::users::create_user(&db, "u", None, false)
        .await
        .unwrap();
    let project = capgrasp_store::projects::create_project(&db, "p", "", user.id)
        .await
        .unwrap();
    let object = objects::insert_object(
        &db,
        &NewObject {
            project_id: project.id,
            name: "box".into(),
            format: "xyz".into(),
            sha256: "0".repeat(64),
            size_bytes: 10,
            scale: 1.0,
            point_count: 1,
            triangle_count: 0,
            bbox: BoundingBox {
                min: [0.0; 3],
                max: [0.1; 3],
            },
            created_by: Some(user.id),
            cloud: vec![[0.0, 0.0, 0.0]],
        },
    )
    .await
    .unwrap();
    Fixture {
        db,
        _tmp: tmp,
        user: user.id,
        project: project.id,
        object: object.id,
    }
}

/// Grasps approaching 0, 10, 20 and 40 degrees away from straight down (-z).
fn tilted_grasps() -> Vec<NewGrasp> {
    [0.0_f64, 10.0, 20.0, 40.0]
        .iter()
        .map(|deg| {
            // Approach is the gripper's +z: turn +z onto -z, then tilt about x.
            let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
            let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), deg.to_radians());
            NewGrasp::from_pose(&Grasp::new(tilt * down, Vector3::new(0.0, 0.0, 0.1)))
        })
        .collect()
}

fn in_cone_flags(grasps: &[grasp_sets::GraspRecord]) -> Vec<Option<bool>> {
    grasps.iter().map(|g| g.in_cone).collect()
}

#[tokio::test]
async fn a_set_keeps_its_cone_when_the_constraint_is_edited_or_deleted() {
    let f = fixture().await;
    let c = constraints::create(
        &f.db,
        &NewConstraint {
            project_id: f.project,
            object_id: Some(f.object),
            name: "down".into(),
            axis: [0.0, 0.0, -1.0],
            half_angle_deg: 30.0,
            frame: Frame::Object,
            created_by: Some(f.user),
        },
    )
    .await
    .unwrap();
    let set = grasp_sets::create_grasp_set(
        &f.db,
        &NewGraspSet {
            project_id: f.project,
            object_id: f.object,
            constraint_id: Some(c.id),
            cone: None,
            name: "first".into(),
            method: "manual".into(),
            params: json!({}),
            job_id: None,
            partial: false,
            created_by: Some(f.user),
        },
        &tilted_grasps(),
    )
    .await
    .unwrap();
    let snapshot = ConeSnapshot {
        axis: [0.0, 0.0, -1.0],
        half_angle_deg: 30.0,
    };
    assert_eq!(
        set.cone,
        Some(snapshot),
        "the constraint's cone is recorded"
    );
    let inside = vec![Some(true), Some(true), Some(true), Some(false)];
    assert_eq!(
        in_cone_flags(&grasp_sets::grasps_of(&f.db, set.id).await.unwrap()),
        inside
    );

    // The constraint narrows to 5 degrees: the set still says 30, and so do the grasps
    // added to it later.
    constraints::update(
        &f.db,
        c.id,
        &ConstraintUpdate {
            half_angle_deg: Some(5.0),
            ..ConstraintUpdate::default()
        },
        f.user,
    )
    .await
    .unwrap();
    grasp_sets::add_grasps(&f.db, set.id, &tilted_grasps()[2..3])
        .await
        .unwrap();
    let again = grasp_sets::get_grasp_set(&f.db, set.id).await.unwrap();
    assert_eq!(again.cone, Some(snapshot));
    let mut expected = inside.clone();
    expected.push(Some(true));
    assert_eq!(
        in_cone_flags(&grasp_sets::grasps_of(&f.db, set.id).await.unwrap()),
        expected,
        "a 20-degree grasp added after the edit is still inside the set's 30-degree cone"
    );

    let metrics = dashboards::grasp_set_metrics(&f.db, ALL, &SetMetricFilter::default())
        .await
        .unwrap();
    assert_eq!(metrics.len(), 1);
    assert_eq!(metrics[0].alpha_deg, Some(30.0));

    // Deleted: the link goes, the snapshot stays.
    constraints::delete(&f.db, c.id, f.user).await.unwrap();
    let after = grasp_sets::get_grasp_set(&f.db, set.id).await.unwrap();
    assert_eq!(after.constraint_id, None);
    assert_eq!(after.cone, Some(snapshot));
    let run = dashboards::get_set_run(&f.db, set.id).await.unwrap();
    assert_eq!(run.alpha_deg, Some(30.0));
}

#[tokio::test]
async fn a_filter_baselines_kept_ratio_is_its_own() {
    let f = fixture().await;
    let cone = Cone::from_degrees(Vector3::new(0.0, 0.0, -1.0), 30.0).unwrap();
    // graspnet-filter sampled 200, kept the 3 inside the cone: every stored grasp is
    // inside, yet its kept ratio is 3 / 200.
    let kept = &tilted_grasps()[..3];
    let new = |method: &str, params| NewGraspSet {
        project_id: f.project,
        object_id: f.object,
        constraint_id: None,
        cone: Some(cone),
        name: method.into(),
        method: method.into(),
        params,
        job_id: None,
        partial: false,
        created_by: Some(f.user),
    };
    let filtered = grasp_sets::create_grasp_set(
        &f.db,
        &new(
            "graspnet-filter",
            json!({"n": 200, "kept_ratio": 0.015, "cone": ConeSnapshot::of(&cone)}),
        ),
        kept,
    )
    .await
    .unwrap();
    // A set whose method reports nothing: the fraction of its grasps in its cone.
    grasp_sets::create_grasp_set(&f.db, &new("manual", json!({})), &tilted_grasps())
        .await
        .unwrap();

    let run = dashboards::get_set_run(&f.db, filtered.id).await.unwrap();
    assert_eq!(run.kept, 3);
    assert_eq!(run.kept_ratio(), Some(0.015));
    let runs = dashboards::list_set_runs(
        &f.db,
        ALL,
        &SetRunFilter::default(),
        &PageRequest::new(None, Some(50)).unwrap(),
    )
    .await
    .unwrap();
    let ratios: Vec<(String, Option<f64>)> = runs
        .items
        .iter()
        .map(|r| (r.method.clone(), r.kept_ratio()))
        .collect();
    assert!(
        ratios.contains(&("manual".into(), Some(0.75))),
        "{ratios:?}"
    );

    let metrics = dashboards::grasp_set_metrics(&f.db, ALL, &SetMetricFilter::default())
        .await
        .unwrap();
    let of = |m: &str| metrics.iter().find(|x| x.method == m).unwrap().kept_ratio;
    assert_eq!(of("graspnet-filter"), Some(0.015));
    assert_eq!(of("manual"), Some(0.75));
}
