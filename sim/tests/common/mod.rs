//! Test helpers: a tiny OBJ reader (vertices and faces only) so the tests do not depend
//! on the scan crate, and paths into the test data vendored in the repository
//! (tests/data/README.md).
#![allow(dead_code)]

use capgrasp_sim::ObjectMesh;
use nalgebra::Point3;

pub fn data(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data")).join(rel)
}

/// Vertices and fan-triangulated faces of an OBJ file (1-based or negative indices,
/// `v/vt/vn` forms).
pub fn read_obj(path: &std::path::Path) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let text = std::fs::read_to_string(path).expect("readable OBJ");
    let mut v = Vec::new();
    let mut f = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).map(|s| s.parse().expect("number")).collect();
                v.push(Point3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<u32> = it
                    .map(|s| {
                        let i: i64 = s.split('/').next().unwrap().parse().expect("index");
                        if i < 0 {
                            (v.len() as i64 + i) as u32
                        } else {
                            (i - 1) as u32
                        }
                    })
                    .collect();
                for k in 1..idx.len().saturating_sub(1) {
                    f.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    (v, f)
}

pub fn load_obj(path: &std::path::Path, scale: f64) -> ObjectMesh {
    let (v, f) = read_obj(path);
    ObjectMesh::scaled(&v, f, scale).expect("valid mesh")
}

pub const MUG_OBJ: &str = "acronym/Mug_10f6e09036350e92b3f21f1137c3c347.obj";
pub const MUG_H5: &str = "acronym/Mug_10f6e09036350e92b3f21f1137c3c347_0.0002682457830986903.h5";
pub const TABLE_OBJ: &str = "acronym/Table_99cf659ae2fe4b87b72437fd995483b.obj";
pub const TABLE_H5: &str = "acronym/Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5";
