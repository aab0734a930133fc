//! Every writer's output reads back as the same scan, with and without a file-name hint.

use std::path::Path;

use capgrasp_scan::{
    Encoding, Format, ReadOptions, Scan, WriteFormat, read_bytes, read_path, write_bytes,
    write_path,
};
use nalgebra::{Point3, Vector3};

fn data(rel: &str) -> std::path::PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data")).join(rel)
}

/// A random object with colours and normals added, so every channel is exercised.
fn rich_mesh() -> Scan {
    let mut scan = read_path(
        &data("objects/random/007.obj"),
        &ReadOptions::with_scale(0.015),
    )
    .unwrap();
    let n = scan.points.len();
    scan.normals = Some(
        scan.points
            .iter()
            .map(|p| {
                let v = p.coords + Vector3::new(0.1, -0.2, 0.3);
                v.normalize()
            })
            .collect(),
    );
    scan.colors = Some(
        (0..n)
            .map(|i| {
                [
                    (i * 7 % 256) as u8,
                    (i * 13 % 256) as u8,
                    255 - (i % 256) as u8,
                ]
            })
            .collect(),
    );
    scan
}

fn rich_cloud() -> Scan {
    let mut cloud = rich_mesh();
    cloud.triangles.clear();
    cloud
}

fn assert_points_eq(a: &[Point3<f32>], b: &[Point3<f32>], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: point count");
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        assert!(
            (p - q).norm() <= 1e-6 * (1.0 + p.coords.norm()),
            "{what}: point {i}: {p} vs {q}"
        );
    }
}

fn assert_normals_eq(a: &Option<Vec<Vector3<f32>>>, b: &Option<Vec<Vector3<f32>>>, what: &str) {
    let (a, b) = (
        a.as_ref().expect(what),
        b.as_ref().unwrap_or_else(|| panic!("{what}: normals lost")),
    );
    assert_eq!(a.len(), b.len(), "{what}");
    for (p, q) in a.iter().zip(b) {
        assert!((p - q).norm() < 1e-5, "{what}: normal {p} vs {q}");
    }
}

fn reread(scan: &Scan, format: WriteFormat, hint: bool) -> Scan {
    let bytes = write_bytes(scan, format).unwrap_or_else(|e| panic!("{format:?}: {e}"));
    let name = format!("out.{}", format.extension());
    read_bytes(
        &bytes,
        hint.then_some(name.as_str()),
        &ReadOptions::default(),
    )
    .unwrap_or_else(|e| panic!("{format:?} (hint {hint}): {e}"))
}

#[test]
fn meshes_round_trip_through_every_mesh_format() {
    let mesh = rich_mesh();
    for format in [
        WriteFormat::PlyAscii,
        WriteFormat::PlyBinary,
        WriteFormat::PlyBinaryBigEndian,
        WriteFormat::Obj,
    ] {
        for hint in [true, false] {
            let back = reread(&mesh, format, hint);
            let what = format!("{format:?} hint={hint}");
            assert_eq!(back.format, format.format(), "{what}");
            assert_eq!(back.encoding, format.encoding(), "{what}");
            assert_points_eq(&mesh.points, &back.points, &what);
            assert_eq!(mesh.triangles, back.triangles, "{what}");
            assert_normals_eq(&mesh.normals, &back.normals, &what);
            assert_eq!(mesh.colors, back.colors, "{what}");
        }
    }
}

#[test]
fn meshes_round_trip_through_stl_as_the_same_triangles() {
    let mesh = rich_mesh();
    for format in [WriteFormat::StlAscii, WriteFormat::StlBinary] {
        for hint in [true, false] {
            let back = reread(&mesh, format, hint);
            assert_eq!(back.format, Format::Stl);
            assert_eq!(back.encoding, format.encoding());
            assert_eq!(back.triangles.len(), mesh.triangles.len(), "{format:?}");
            for (t, u) in mesh.triangles.iter().zip(&back.triangles) {
                for k in 0..3 {
                    let (p, q) = (mesh.points[t[k] as usize], back.points[u[k] as usize]);
                    assert!((p - q).norm() < 1e-6, "{format:?}: {p} vs {q}");
                }
            }
            assert!(back.points.len() <= mesh.points.len());
        }
    }
}

#[test]
fn clouds_round_trip_through_every_cloud_format() {
    let cloud = rich_cloud();
    for format in WriteFormat::ALL.into_iter().filter(|f| f.holds_clouds()) {
        for hint in [true, false] {
            let back = reread(&cloud, format, hint);
            let what = format!("{format:?} hint={hint}");
            assert_eq!(back.format, format.format(), "{what}");
            assert!(!back.is_mesh(), "{what}");
            assert_points_eq(&cloud.points, &back.points, &what);
            assert_normals_eq(&cloud.normals, &back.normals, &what);
            assert_eq!(cloud.colors, back.colors, "{what}");
        }
    }
}

#[test]
fn plain_clouds_round_trip_without_optional_channels() {
    let cloud = Scan::cloud(
        (0..500)
            .map(|i| Point3::new(i as f32 * 1e-3, (i % 7) as f32 * -2e-3, 0.25))
            .collect(),
        None,
    );
    for format in WriteFormat::ALL.into_iter().filter(|f| f.holds_clouds()) {
        let back = reread(&cloud, format, false);
        assert_points_eq(&cloud.points, &back.points, &format!("{format:?}"));
        assert!(
            back.normals.is_none() && back.colors.is_none(),
            "{format:?}"
        );
    }
}

#[test]
fn stl_refuses_point_clouds() {
    let err = write_bytes(&rich_cloud(), WriteFormat::StlBinary).unwrap_err();
    assert!(err.to_string().contains("point cloud"), "{err}");
}

#[test]
fn files_written_to_disk_read_back_with_scale() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = rich_mesh();
    for format in WriteFormat::ALL {
        let path = dir.path().join(format!("m.{}", format.extension()));
        write_path(&mesh, format, &path).unwrap();
        // Read as if the file were in millimetres: every coordinate scales by 1e-3.
        let back = read_path(&path, &ReadOptions::with_scale(1e-3)).unwrap();
        let (lo, hi) = back.bbox();
        let (mlo, mhi) = mesh.bbox();
        assert!((lo.coords * 1e3 - mlo.coords).norm() < 1e-5, "{format:?}");
        assert!((hi.coords * 1e3 - mhi.coords).norm() < 1e-5, "{format:?}");
        assert!((back.scale - 1e-3).abs() < 1e-15);
    }
}

#[test]
fn compressed_pcd_is_smaller_than_binary_for_structured_clouds() {
    let pts = (0..4096)
        .map(|i| Point3::new((i % 64) as f32 * 0.01, (i / 64) as f32 * 0.01, 0.5))
        .collect();
    let cloud = Scan::cloud(pts, None);
    let binary = write_bytes(&cloud, WriteFormat::PcdBinary).unwrap();
    let packed = write_bytes(&cloud, WriteFormat::PcdBinaryCompressed).unwrap();
    assert!(
        packed.len() < binary.len() * 3 / 4,
        "{} vs {}",
        packed.len(),
        binary.len()
    );
    let back = read_bytes(&packed, None, &ReadOptions::default()).unwrap();
    assert_eq!(back.encoding, Encoding::BinaryCompressed);
    assert_eq!(back.points, cloud.points);
}
