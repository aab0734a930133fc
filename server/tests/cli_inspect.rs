//! `capgrasp inspect` run as the built binary.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_capgrasp");
/// The test data vendored in the repository (tests/data/README.md).
const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data");
const GRIPPER: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/data/grippers/franka_panda"
);
const MALFORMED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../scan/tests/malformed");

#[test]
fn inspect_json_describes_a_random_object_in_metres() {
    let out = Command::new(BIN)
        .args([
            "--json",
            "inspect",
            &format!("{DATA}/objects/random/000.obj"),
            "--scale",
            "0.015",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        stdout.trim().lines().count(),
        1,
        "one JSON object: {stdout}"
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["format"], "obj");
    let vertices = std::fs::read_to_string(format!("{DATA}/objects/random/000.obj"))
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("v "))
        .count();
    assert_eq!(v["points"].as_u64().unwrap() as usize, vertices);
    assert!(v["faces"].as_u64().unwrap() > 0);
    let lo: Vec<f64> = serde_json::from_value(v["bbox_min"].clone()).unwrap();
    let hi: Vec<f64> = serde_json::from_value(v["bbox_max"].clone()).unwrap();
    let extent = (0..3).map(|i| hi[i] - lo[i]).fold(0.0, f64::max);
    assert!(
        (0.05..0.25).contains(&extent),
        "extent {extent} m after scale 0.015"
    );
    assert_eq!(v["scale"], 0.015);
}

#[test]
fn inspect_prints_human_output_for_the_gripper_stl() {
    let out = Command::new(BIN)
        .args([
            "inspect",
            &format!("{GRIPPER}/franka_gripper_collision_mesh.stl"),
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        stdout.contains("format:    STL (binary little endian)"),
        "{stdout}"
    );
    assert!(stdout.contains("units:     m"), "{stdout}");
}

#[test]
fn inspect_rejects_a_malformed_file_with_exit_code_2() {
    let out = Command::new(BIN)
        .args(["inspect", &format!("{MALFORMED}/ply_truncated_binary.ply")])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty(), "nothing on stdout");
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("the header says 1000 vertices but the file ends after 12"),
        "{stderr}"
    );
    let out = Command::new(BIN)
        .args([
            "--json",
            "inspect",
            &format!("{MALFORMED}/random_bytes.bin"),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err: serde_json::Value = serde_json::from_slice(&out.stderr).unwrap();
    assert_eq!(err["error"], "bad_input");
}

#[test]
fn inspect_rejects_a_missing_file_and_a_bad_scale() {
    for args in [
        vec!["inspect", "/nonexistent/x.ply"],
        vec![
            "inspect",
            &format!("{DATA}/objects/random/000.obj"),
            "--scale",
            "-1",
        ],
    ] {
        let out = Command::new(BIN).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(out.stdout.is_empty());
        assert!(!out.stderr.is_empty());
    }
}

#[test]
fn a_scale_that_overflows_the_coordinates_or_is_not_positive_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("ten.xyz");
    std::fs::write(&file, "0 0 0\n10 0 0\n0 10 0\n").unwrap();
    let file = file.to_str().unwrap();
    for (scale, says) in [
        ("1e38", "infinite"),
        ("1e300", "invalid scale"),
        ("0", "invalid scale"),
        ("-0.5", "invalid scale"),
        ("NaN", "invalid scale"),
    ] {
        let out = Command::new(BIN)
            .args(["inspect", file, &format!("--scale={scale}")])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{scale}: {stderr}");
        assert!(out.stdout.is_empty(), "{scale}");
        assert!(stderr.contains(says), "{scale}: {stderr}");
    }
    let out = Command::new(BIN)
        .args(["--json", "inspect", file, "--scale=1e30"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn sample_refuses_half_angles_outside_0_to_180() {
    for alpha in ["0", "-5", "200", "NaN"] {
        let out = Command::new(BIN)
            .args([
                "sample",
                "--object",
                &format!("{DATA}/objects/random/000.obj"),
                "--axis",
                "0,0,1",
                &format!("--alpha={alpha}"),
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{alpha}: {stderr}");
        assert!(stderr.contains("half-angle"), "{alpha}: {stderr}");
    }
}
