//! Files written by another program (a Python script, byte by byte from the format
//! specs), kept in fuzz/seeds/ as the fuzzers' starting corpus: the readers must get
//! exactly the tetrahedron they describe.

use std::path::Path;

use capgrasp_scan::{Encoding, Format, ReadOptions, read_path};
use nalgebra::Point3;

const SEEDS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../fuzz/seeds");

fn tetra() -> [Point3<f32>; 4] {
    [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.05, 0.0, 0.0),
        Point3::new(0.0, 0.05, 0.0),
        Point3::new(0.0, 0.0, 0.05),
    ]
}

const COLORS: [[u8; 3]; 4] = [[255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]];

#[test]
fn independent_files_read_as_the_tetrahedron() {
    let cases: &[(&str, Format, Encoding, bool, bool, bool)] = &[
        // name, format, encoding, mesh, normals, colours
        (
            "tetra_ascii.ply",
            Format::Ply,
            Encoding::Ascii,
            true,
            true,
            true,
        ),
        (
            "tetra_binary_little_endian.ply",
            Format::Ply,
            Encoding::BinaryLittleEndian,
            true,
            true,
            true,
        ),
        (
            "tetra_binary_big_endian.ply",
            Format::Ply,
            Encoding::BinaryBigEndian,
            true,
            true,
            true,
        ),
        (
            "cloud_ascii.pcd",
            Format::Pcd,
            Encoding::Ascii,
            false,
            true,
            true,
        ),
        (
            "cloud_binary.pcd",
            Format::Pcd,
            Encoding::BinaryLittleEndian,
            false,
            true,
            true,
        ),
        (
            "cloud_binary_compressed.pcd",
            Format::Pcd,
            Encoding::BinaryCompressed,
            false,
            true,
            true,
        ),
        ("tetra.obj", Format::Obj, Encoding::Ascii, true, true, false),
        (
            "tetra_binary.stl",
            Format::Stl,
            Encoding::BinaryLittleEndian,
            true,
            false,
            false,
        ),
        (
            "tetra_ascii.stl",
            Format::Stl,
            Encoding::Ascii,
            true,
            false,
            false,
        ),
        (
            "cloud.xyz",
            Format::Xyz,
            Encoding::Ascii,
            false,
            true,
            false,
        ),
        (
            "cloud.csv",
            Format::Xyz,
            Encoding::Ascii,
            false,
            false,
            true,
        ),
    ];
    for &(name, format, encoding, mesh, normals, colors) in cases {
        let scan = read_path(&Path::new(SEEDS).join(name), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((scan.format, scan.encoding), (format, encoding), "{name}");
        assert_eq!(scan.is_mesh(), mesh, "{name}");
        assert_eq!(scan.normals.is_some(), normals, "{name}");
        assert_eq!(scan.colors.is_some(), colors, "{name}");
        let mut got = scan.points.clone();
        got.sort_by(|a, b| {
            a.coords
                .as_slice()
                .partial_cmp(b.coords.as_slice())
                .unwrap()
        });
        let mut want = tetra().to_vec();
        want.sort_by(|a, b| {
            a.coords
                .as_slice()
                .partial_cmp(b.coords.as_slice())
                .unwrap()
        });
        assert_eq!(got, want, "{name}");
        if mesh {
            assert_eq!(scan.triangles.len(), 4, "{name}");
            // The file's first face is (0, 2, 1): check it through positions.
            let first = scan.triangles[0].map(|i| scan.points[i as usize]);
            assert_eq!(first, [tetra()[0], tetra()[2], tetra()[1]], "{name}");
        }
        if colors {
            assert_eq!(scan.colors.as_deref(), Some(&COLORS[..]), "{name}");
        }
        if normals && format != Format::Obj {
            let n = scan.normals.as_ref().unwrap();
            assert_eq!(n[1], nalgebra::Vector3::new(1.0, 0.0, 0.0), "{name}");
            assert_eq!(n[3], nalgebra::Vector3::new(0.0, 0.0, 1.0), "{name}");
        }
    }
}
