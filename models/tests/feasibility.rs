//! The cloud-based feasibility term: what it penalises, what it leaves alone, that it
//! never moves a grasp out of the cone, and that switching it off gives back the
//! paper's sampler bit for bit.

mod common;

use capgrasp_models::feasibility::{CloudFeasibility, FeasibilityConfig};
use capgrasp_models::sampler::FEASIBILITY_CONFIG;
use capgrasp_models::task::Silent;
use capgrasp_models::{Cone, Grasp, RefineMode, Sampler};
use common::*;
use nalgebra::{Point3, Vector3};

/// What the shipped weights sample on [`golden_run`]'s cloud with the feasibility term
/// switched off: the paper's sampler. First written by the sampler of commit dae1762,
/// before the term existed; rewritten only when the shipped weights or the networks'
/// forward change, with `CAPGRASP_WRITE_GOLDEN=1 cargo nextest run --workspace -E
/// 'test(switched_off_it_reproduces_the_paper_sampler)'` (the models' git history says
/// which change it followed).
const GOLDEN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/sampler_golden.json"
);

fn shipped() -> Sampler {
    Sampler::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("weights")).unwrap()
}

fn golden_cloud() -> Vec<Point3<f32>> {
    box_cloud(Vector3::new(0.1, 0.0, 0.5), 600, 6)
}

fn golden_cone() -> Cone {
    Cone::from_degrees(Vector3::new(0.0, 0.3, -1.0), 40.0).unwrap()
}

/// The grasps, scores and cone flags of `s` on a small box cloud, for no refinement and
/// both Metropolis-Hastings refinements.
fn golden_run(s: &Sampler) -> serde_json::Value {
    let mut runs = serde_json::Map::new();
    for mode in [
        RefineMode::None,
        RefineMode::Constrained,
        RefineMode::Unconstrained,
    ] {
        let out = s
            .sample(&golden_cloud(), &golden_cone(), 24, mode, 7, &Silent)
            .unwrap();
        let rows: Vec<serde_json::Value> = out
            .grasps
            .iter()
            .map(|g| {
                serde_json::json!({
                    "q": g.grasp.wxyz(),
                    "p": g.grasp.position_array(),
                    "score": g.score,
                    "in_cone": g.in_cone,
                })
            })
            .collect();
        runs.insert(format!("{mode:?}"), serde_json::Value::Array(rows));
    }
    serde_json::Value::Object(runs)
}

/// Whether two runs hold the same grasps in the same order, equal up to float rounding
/// (gemm kernels differ in their last bits between builds and processors).
fn same_run(a: &serde_json::Value, b: &serde_json::Value) -> Result<(), String> {
    let (a, b) = (a.as_object().unwrap(), b.as_object().unwrap());
    if a.keys().ne(b.keys()) {
        return Err("different modes".into());
    }
    for (mode, rows) in a {
        let (ra, rb) = (rows.as_array().unwrap(), b[mode].as_array().unwrap());
        if ra.len() != rb.len() {
            return Err(format!("{mode}: {} vs {} grasps", ra.len(), rb.len()));
        }
        for (i, (x, y)) in ra.iter().zip(rb).enumerate() {
            if x["in_cone"] != y["in_cone"] {
                return Err(format!("{mode} grasp {i}: in_cone differs"));
            }
            let nums = |v: &serde_json::Value| -> Vec<f64> {
                let mut out: Vec<f64> = ["q", "p"]
                    .iter()
                    .flat_map(|k| {
                        v[*k]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|n| n.as_f64().unwrap())
                    })
                    .collect();
                out.push(v["score"].as_f64().unwrap());
                out
            };
            let worst = nums(x)
                .iter()
                .zip(nums(y))
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            if worst > 1e-5 {
                return Err(format!("{mode} grasp {i}: differs by {worst}"));
            }
        }
    }
    Ok(())
}

#[test]
fn switched_off_it_reproduces_the_paper_sampler() {
    let mut s = shipped();
    assert!(s.feasibility.enabled, "loaded CAPGrasp weights have it on");
    s.feasibility = FeasibilityConfig::disabled();
    if std::env::var_os("CAPGRASP_WRITE_GOLDEN").is_some() {
        let run = serde_json::to_string_pretty(&golden_run(&s)).unwrap();
        std::fs::write(GOLDEN, run + "\n").unwrap();
    }
    let golden: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(GOLDEN).unwrap()).unwrap();
    same_run(&golden_run(&s), &golden).unwrap();
    // And with it on, the same request returns other grasps.
    s.feasibility = FeasibilityConfig::default();
    assert!(same_run(&golden_run(&s), &golden).is_err());
}

/// A grasp approaching along -z whose pads close along y on the point `centre`.
fn top_down_closing_along_y(centre: Vector3<f64>) -> Grasp {
    let g = grasp_towards(
        Vector3::new(0.0, 0.0, -1.0),
        centre,
        std::f64::consts::FRAC_PI_2,
    );
    assert!(g.closing_axis().y.abs() > 0.999, "{:?}", g.closing_axis());
    assert!(g.approach().z < -0.999);
    g
}

/// The 6 x 4 x 8 cm box of `box_cloud` at the origin, densely sampled.
fn cloud() -> Vec<Point3<f32>> {
    box_cloud(Vector3::zeros(), 2000, 11)
}

fn f_of(g: &Grasp, cloud: &[Point3<f32>]) -> f32 {
    let f = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
    f.scores(std::slice::from_ref(g), cloud)[0]
}

#[test]
fn a_clear_antipodal_grasp_on_the_box_is_left_alone() {
    let cloud = cloud();
    // Pads across the 4 cm side, 1.5 cm below the top face: the palm stays above the
    // box, the fingers 2 cm clear of its sides.
    let clear = top_down_closing_along_y(Vector3::new(0.0, 0.0, 0.025));
    let f = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
    let counts = f.counts(&clear, &cloud);
    assert!(counts.in_hand < 0.5, "{counts:?}");
    assert!(counts.between_pads > 30.0, "{counts:?}");
    assert!(f_of(&clear, &cloud) > 0.99, "{}", f_of(&clear, &cloud));
    // One stray point inside the palm (a scan outlier) does not change that.
    let mut noisy = cloud.clone();
    noisy.push(Point3::new(0.0, 0.0, 0.06));
    assert!(f_of(&clear, &noisy) > 0.99);
}

#[test]
fn a_hand_through_the_box_is_penalised() {
    let cloud = cloud();
    // The same grasp 6 cm deeper: the palm is inside the box.
    let palm_in = top_down_closing_along_y(Vector3::new(0.0, 0.0, -0.035));
    let f = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
    assert!(f.counts(&palm_in, &cloud).in_hand > 20.0);
    assert!(f_of(&palm_in, &cloud) < 1e-3, "{}", f_of(&palm_in, &cloud));
    // Shifted 3 cm along the closing axis: one finger passes through the box side.
    let finger_in = top_down_closing_along_y(Vector3::new(0.0, 0.03, 0.025));
    assert!(f.counts(&finger_in, &cloud).in_hand > 5.0);
    assert!(
        f_of(&finger_in, &cloud) < 0.05,
        "{}",
        f_of(&finger_in, &cloud)
    );
}

#[test]
fn a_grasp_closing_on_nothing_gets_a_low_value() {
    let cloud = cloud();
    // Far from the cloud: nothing anywhere near the hand.
    let far = top_down_closing_along_y(Vector3::new(0.3, 0.2, 0.0));
    assert_eq!(f_of(&far, &cloud), 0.0);
    // Beside the box, the pads 1 cm past its 6 cm side: clear, but nothing between them.
    let beside = top_down_closing_along_y(Vector3::new(0.0505, 0.0, 0.025));
    let f = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
    let counts = f.counts(&beside, &cloud);
    assert!(
        counts.in_hand < 0.5 && counts.between_pads < 0.5,
        "{counts:?}"
    );
    assert!(f_of(&beside, &cloud) < 0.2);
}

fn with_contacts() -> CloudFeasibility {
    CloudFeasibility::franka_panda(&FeasibilityConfig {
        contact_weight: 1.0,
        ..FeasibilityConfig::default()
    })
    .unwrap()
}

#[test]
fn pads_on_flat_faces_across_the_closing_axis_keep_the_contact_factor() {
    let clear = top_down_closing_along_y(Vector3::new(0.0, 0.0, 0.025));
    let counts = with_contacts().counts(&clear, &cloud());
    assert!(counts.contact > 0.99, "{counts:?}");
    // Off by default: the factor is 1 whatever the contacts.
    let off = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
    assert_eq!(off.counts(&clear, &cloud()).contact, 1.0);
}

#[test]
fn pads_on_slanted_faces_or_edges_lose_the_contact_factor() {
    let f = with_contacts();
    let clear = top_down_closing_along_y(Vector3::new(0.0, 0.0, 0.025));
    // The box turned about the approach axis: at 30 degrees the pads meet faces 30
    // degrees off the closing axis (past the 20-degree cone), at 45 degrees its
    // vertical edges.
    let turned = |deg: f32| -> Vec<Point3<f32>> {
        let r = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
        box_cloud(Vector3::zeros(), 4000, 12)
            .into_iter()
            .map(|p| r * p)
            .collect()
    };
    let slanted = f.counts(&clear, &turned(30.0)).contact;
    let edges = f.counts(&clear, &turned(45.0)).contact;
    assert!(slanted < 0.75, "{slanted}");
    assert!(edges < 0.1, "{edges}");
    // A small turn stays inside the cone.
    assert!(f.counts(&clear, &turned(8.0)).contact > 0.99);
}

#[test]
fn a_side_the_scan_did_not_see_is_no_evidence_against_the_contacts() {
    // A depth view from +y sees only the +y face of the box (and the top): on the -y
    // side the pad's first point is the top face's rim, a face seen edge-on, which is
    // no evidence; the +y face is flat; the factor stays 1.
    let seen: Vec<Point3<f32>> = cloud().into_iter().filter(|p| p.y > -0.0199).collect();
    let clear = top_down_closing_along_y(Vector3::new(0.0, 0.0, 0.025));
    assert!(with_contacts().counts(&clear, &seen).contact > 0.99);
}

#[test]
fn scores_are_the_same_in_parallel_and_in_any_frame() {
    let cloud = cloud();
    let grasps: Vec<Grasp> = (0..300)
        .map(|i| {
            let t = i as f64 * 0.37;
            grasp_towards(
                Vector3::new(t.sin(), t.cos(), -1.0),
                Vector3::new(
                    0.02 * t.cos(),
                    0.02 * (1.3 * t).sin(),
                    0.03 * (0.7 * t).cos(),
                ),
                t,
            )
        })
        .collect();
    let f = CloudFeasibility::franka_panda(&FeasibilityConfig::default()).unwrap();
    let all = f.scores(&grasps, &cloud);
    for (g, v) in grasps.iter().zip(&all) {
        assert_eq!(*v, f.scores(std::slice::from_ref(g), &cloud)[0]);
    }
    assert!(all.iter().all(|v| (0.0..=1.0).contains(v)));
    assert!(all.iter().any(|v| *v > 0.9) && all.iter().any(|v| *v < 0.1));
    // Moving the cloud and the grasps together changes nothing but rounding.
    let iso = nalgebra::Isometry3::new(Vector3::new(0.3, -0.1, 0.7), Vector3::new(0.4, 1.1, -0.2));
    let moved: Vec<Point3<f32>> = cloud
        .iter()
        .map(|p| (iso * p.cast::<f64>()).cast::<f32>())
        .collect();
    let moved_grasps: Vec<Grasp> = grasps.iter().map(|g| g.transformed_by(&iso)).collect();
    for (a, b) in f.scores(&moved_grasps, &moved).iter().zip(&all) {
        assert!((a - b).abs() < 0.02, "{a} vs {b}");
    }
}

#[test]
fn switched_on_it_keeps_the_cone_and_ranks_by_the_product() {
    let s = shipped();
    let cloud = golden_cloud();
    for (axis, alpha) in [
        (Vector3::new(0.0, 0.3, -1.0), 30.0),
        (Vector3::new(1.0, 0.0, 0.0), 60.0),
        (Vector3::new(0.0, -1.0, 0.2), 15.0),
    ] {
        let cone = Cone::from_degrees(axis, alpha).unwrap();
        let out = s
            .sample(&cloud, &cone, 40, RefineMode::Constrained, 3, &Silent)
            .unwrap();
        assert_eq!(out.kept_ratio, 1.0);
        assert!(out.grasps.iter().all(|g| g.in_cone));
        for g in &out.grasps {
            let (d, f) = (g.discriminator.unwrap(), g.feasibility.unwrap());
            assert_eq!(g.score, d * f);
            assert!((0.0..=1.0).contains(&f));
        }
        assert!(out.grasps.windows(2).all(|w| w[0].score >= w[1].score));
    }
    // Switched off: the discriminator's score alone, no feasibility in the output.
    let mut off = shipped();
    off.feasibility = FeasibilityConfig::disabled();
    let out = off
        .sample(&cloud, &golden_cone(), 10, RefineMode::None, 3, &Silent)
        .unwrap();
    for g in &out.grasps {
        assert_eq!(g.feasibility, None);
        assert_eq!(g.discriminator, Some(g.score));
    }
    let json = serde_json::to_value(out.grasps[0]).unwrap();
    assert!(json.get("feasibility").is_none() && json.get("discriminator").is_some());
}

#[test]
fn the_ranking_scores_include_the_term_and_the_plain_scores_do_not() {
    let s = shipped();
    let cloud = golden_cloud();
    let cone = golden_cone();
    let grasps: Vec<Grasp> = s
        .sample(&cloud, &cone, 12, RefineMode::None, 5, &Silent)
        .unwrap()
        .grasps
        .iter()
        .map(|g| g.grasp)
        .collect();
    let mut off = shipped();
    off.feasibility = FeasibilityConfig::disabled();
    assert_eq!(
        s.scores_in_cone(&cloud, &cone, &grasps).unwrap(),
        off.scores_in_cone(&cloud, &cone, &grasps).unwrap()
    );
    let on = s.ranking_scores_in_cone(&cloud, &cone, &grasps, 1).unwrap();
    let d = off
        .ranking_scores_in_cone(&cloud, &cone, &grasps, 1)
        .unwrap();
    assert!(on.iter().zip(&d).all(|(a, b)| a <= b));
    assert_ne!(on, d);
}

#[test]
fn a_weights_folder_can_switch_it_off() {
    let dir = tempfile::tempdir().unwrap();
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("weights");
    for f in [
        "sampler.json",
        "sampler.safetensors",
        "discriminator.json",
        "discriminator.safetensors",
    ] {
        std::fs::copy(src.join(f), dir.path().join(f)).unwrap();
    }
    assert_eq!(
        Sampler::load(dir.path()).unwrap().feasibility,
        FeasibilityConfig::default()
    );
    let file = dir.path().join(FEASIBILITY_CONFIG);
    std::fs::write(&file, r#"{"enabled": false}"#).unwrap();
    assert_eq!(
        Sampler::load(dir.path()).unwrap().feasibility,
        FeasibilityConfig::disabled()
    );
    std::fs::write(&file, r#"{"margin": 0.004, "stray_points": 0}"#).unwrap();
    let s = Sampler::load(dir.path()).unwrap();
    assert!(s.feasibility.enabled);
    assert_eq!(
        (s.feasibility.margin, s.feasibility.stray_points),
        (0.004, 0.0)
    );
    // A misspelt key or a bad value is an error, not a silent default.
    for bad in [r#"{"enable": false}"#, r#"{"margin": -1}"#, "not json"] {
        std::fs::write(&file, bad).unwrap();
        let e = Sampler::load(dir.path()).err().expect(bad).to_string();
        assert!(e.contains("feasibility"), "{e}");
    }
}
