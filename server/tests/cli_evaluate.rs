//! `capgrasp evaluate` end to end: ACRONYM .h5 with labels, a JSON grasp list, bad input.

use std::process::Command;

/// A file of the test data vendored in the repository (tests/data/README.md).
fn data(rel: &str) -> String {
    format!("{}/../tests/data/{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn capgrasp(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_capgrasp"))
        .args(args)
        .output()
        .expect("capgrasp runs")
}

#[test]
fn acronym_file_reports_agreement() {
    let out = capgrasp(&[
        "--json",
        "evaluate",
        "--object",
        &data("acronym/Mug_10f6e09036350e92b3f21f1137c3c347.obj"),
        "--grasps",
        &data("acronym/Mug_10f6e09036350e92b3f21f1137c3c347_0.0002682457830986903.h5"),
        "--stage",
        "analytic",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["grasps"], 2000);
    assert!(v["successes"].as_u64().unwrap() > 100);
    assert!(v["collisions"].as_u64().is_some());
    assert!(v["elapsed_s"].as_f64().unwrap() > 0.0);
    let acc = v["agreement"]["accuracy"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&acc));
    let c = &v["agreement"]["confusion"];
    let total: u64 = [
        "true_positive",
        "false_positive",
        "true_negative",
        "false_negative",
    ]
    .iter()
    .map(|k| c[*k].as_u64().unwrap())
    .sum();
    assert_eq!(total, 2000);
}

#[test]
fn json_grasps_on_a_box_both_stages() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("box.obj");
    // A 5 cm cube centred at the origin, outward faces.
    let mut s = String::new();
    for i in 0..8 {
        let c = |b: i32| if i & b == 0 { -0.025 } else { 0.025 };
        s.push_str(&format!("v {} {} {}\n", c(1), c(2), c(4)));
    }
    for f in [
        [1, 3, 2],
        [2, 3, 4],
        [5, 6, 7],
        [6, 8, 7],
        [1, 2, 5],
        [2, 6, 5],
        [3, 7, 4],
        [4, 7, 8],
        [1, 5, 3],
        [3, 5, 7],
        [2, 4, 6],
        [4, 8, 6],
    ] {
        s.push_str(&format!("f {} {} {}\n", f[0], f[1], f[2]));
    }
    std::fs::write(&obj, s).unwrap();
    // Top-down across the x faces (fingers along x, approach -z), and one in the air.
    let grasps = dir.path().join("g.json");
    std::fs::write(
        &grasps,
        r#"[{"q":[0,1,0,0],"p":[0,0,0.09375]},{"q":[0,1,0,0],"p":[0.5,0,0.09375]}]"#,
    )
    .unwrap();
    let out = capgrasp(&[
        "--json",
        "evaluate",
        "--object",
        obj.to_str().unwrap(),
        "--grasps",
        grasps.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["grasps"], 2);
    assert_eq!(v["successes"], 1);
    assert!(v.get("agreement").is_none());
    let human = capgrasp(&[
        "evaluate",
        "--object",
        obj.to_str().unwrap(),
        "--grasps",
        grasps.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&human.stdout).contains("successes 1"));
}

#[test]
fn bad_input_exits_with_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let grasps = dir.path().join("g.json");
    std::fs::write(&grasps, "[1, 2, 3]").unwrap();
    let out = capgrasp(&[
        "--json",
        "evaluate",
        "--object",
        &data("acronym/Mug_10f6e09036350e92b3f21f1137c3c347.obj"),
        "--grasps",
        grasps.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("grasp"));
    let missing = capgrasp(&[
        "evaluate",
        "--object",
        "/nonexistent.obj",
        "--grasps",
        grasps.to_str().unwrap(),
    ]);
    assert_eq!(missing.status.code(), Some(2));
    // An unknown stage is refused, not read as the default.
    let stage = capgrasp(&[
        "evaluate",
        "--object",
        &data("acronym/Mug_10f6e09036350e92b3f21f1137c3c347.obj"),
        "--grasps",
        grasps.to_str().unwrap(),
        "--stage",
        "sideways",
    ]);
    assert_eq!(stage.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&stage.stderr).contains("unknown stage"));
}
