//! Reading real meshes: the random objects and ACRONYM's files vendored in tests/data
//! (tests/data/README.md) and the Panda gripper's meshes in models/data.

use std::path::{Path, PathBuf};

use capgrasp_scan::{Encoding, ErrorKind, Format, ReadOptions, Units, read_path};

fn data(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data")).join(rel)
}

/// The product's own copies of the Panda gripper's meshes.
fn gripper(name: &str) -> PathBuf {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/data/grippers/franka_panda"
    ))
    .join(name)
}

fn vertex_lines(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("v "))
        .count()
}

#[test]
fn every_random_object_reads_as_a_centimetre_scale_mesh() {
    let dir = data("objects/random");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "obj"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 13);
    let options = ReadOptions::with_scale(0.015);
    for path in &files {
        if path.ends_with("168.obj") {
            // The one broken object of the set: every vertex is "nan nan nan".
            let err = read_path(path, &options).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::NonFinite, "{err}");
            assert!(err.to_string().contains("vertex 0 has a NaN"), "{err}");
            continue;
        }
        let scan = read_path(path, &options).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(scan.format, Format::Obj);
        assert!(scan.is_mesh(), "{}", path.display());
        assert!(scan.triangles.len() >= 20, "{}", path.display());
        let extent = scan.extent();
        assert!(
            (0.01..0.25).contains(&extent),
            "{}: extent {extent}",
            path.display()
        );
        assert!(scan.points.len() <= vertex_lines(path));
        assert!((scan.scale - 0.015).abs() < 1e-12);
    }
}

#[test]
fn gripper_meshes_read_in_metres() {
    for name in ["hand.obj", "finger.obj"] {
        let path = gripper(name);
        let scan = read_path(&path, &ReadOptions::default()).unwrap();
        assert!(scan.is_mesh());
        assert_eq!(scan.points.len(), vertex_lines(&path), "{name}");
        assert_eq!(scan.units_guess, Units::Metres, "{name}");
        assert!(
            scan.extent() < 0.25 && scan.extent() > 0.01,
            "{name}: {}",
            scan.extent()
        );
    }
}

#[test]
fn acronym_meshes_read() {
    for name in [
        "Mug_10f6e09036350e92b3f21f1137c3c347.obj",
        "Table_99cf659ae2fe4b87b72437fd995483b.obj",
    ] {
        let path = data(&format!("acronym/{name}"));
        let scan = read_path(&path, &ReadOptions::default()).unwrap();
        assert!(scan.is_mesh() && scan.triangles.len() > 100, "{name}");
    }
}

#[test]
fn acronym_collision_stl_matches_the_documented_gripper_box() {
    let scan = read_path(
        &gripper("franka_gripper_collision_mesh.stl"),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(scan.format, Format::Stl);
    assert!(scan.is_mesh());
    let (lo, hi) = scan.bbox();
    // README: palm x +-0.100, y +-0.032, z -0.026..; fingers up to z 0.1122.
    assert!(
        (lo.x + 0.100).abs() < 0.01 && (hi.x - 0.100).abs() < 0.01,
        "{lo} {hi}"
    );
    assert!(
        (hi.z - 0.1122).abs() < 0.005 && (lo.z + 0.026).abs() < 0.01,
        "{lo} {hi}"
    );
    // Shared vertices are merged: far fewer vertices than 3 per triangle.
    assert!(scan.points.len() < scan.triangles.len() * 2);
    let _ = Encoding::BinaryLittleEndian;
}
