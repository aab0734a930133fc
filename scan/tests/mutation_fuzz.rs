//! Bounded property-based fuzzing in the normal test suite: valid files in every format,
//! mutated (truncated, bytes flipped, bytes inserted or removed, header numbers
//! replaced), must read to a valid scan or a typed error, never a panic.

use std::panic::{AssertUnwindSafe, catch_unwind};

use capgrasp_scan::{Limits, ReadOptions, Scan, WriteFormat, read_bytes, write_bytes};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

fn seed_files() -> Vec<(WriteFormat, Vec<u8>)> {
    // A small closed mesh (an octahedron) with normals and colours.
    let points: Vec<Point3<f32>> = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ]
    .iter()
    .map(|c| Point3::new(c[0] * 0.05, c[1] * 0.05, c[2] * 0.05))
    .collect();
    let triangles = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    let mut mesh = Scan::mesh(points.clone(), triangles);
    mesh.normals = Some(
        points
            .iter()
            .map(|p| p.coords.normalize())
            .collect::<Vec<Vector3<f32>>>(),
    );
    mesh.colors = Some((0..6).map(|i| [i * 40, 255 - i * 40, 7]).collect());
    let mut cloud = mesh.clone();
    cloud.triangles.clear();
    WriteFormat::ALL
        .into_iter()
        .map(|f| {
            let source = if f.holds_clouds()
                && f.format() != capgrasp_scan::Format::Obj
                && f.format() != capgrasp_scan::Format::Ply
            {
                &cloud
            } else {
                &mesh
            };
            (f, write_bytes(source, f).unwrap())
        })
        .collect()
}

#[derive(Debug, Clone)]
enum Mutation {
    Truncate(usize),
    Flip(usize, u8),
    Insert(usize, u8),
    Remove(usize),
    /// Replace the n-th run of digits with another number.
    Number(usize, u64),
    /// Copy line `from` to before line `to` (duplicated header lines and elements).
    CopyLine(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Flip(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        any::<usize>().prop_map(Mutation::Remove),
        (
            0usize..40,
            prop_oneof![
                Just(0u64),
                Just(u32::MAX as u64),
                Just(u64::MAX),
                0u64..100,
                any::<u64>()
            ]
        )
            .prop_map(|(n, v)| Mutation::Number(n, v)),
        (0usize..30, 0usize..30).prop_map(|(a, b)| Mutation::CopyLine(a, b)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let len = bytes.len().max(1);
    match *m {
        Mutation::Truncate(i) => bytes.truncate(i % len),
        Mutation::Flip(i, b) if !bytes.is_empty() => bytes[i % len] ^= b | 1,
        Mutation::Insert(i, b) => bytes.insert(i % (bytes.len() + 1), b),
        Mutation::Remove(i) if !bytes.is_empty() => {
            bytes.remove(i % len);
        }
        Mutation::Number(n, v) => {
            let mut runs = Vec::new();
            let mut i = 0;
            while i < bytes.len() {
                if bytes[i].is_ascii_digit() {
                    let start = i;
                    while i < bytes.len() && bytes[i].is_ascii_digit() {
                        i += 1;
                    }
                    runs.push(start..i);
                } else {
                    i += 1;
                }
            }
            if let Some(r) = runs.get(n % runs.len().max(1)).cloned() {
                bytes.splice(r, v.to_string().into_bytes());
            }
        }
        Mutation::CopyLine(from, to) => {
            let mut lines: Vec<Vec<u8>> =
                bytes.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
            if let Some(line) = lines.get(from % lines.len()).cloned() {
                let at = to % lines.len();
                lines.insert(at, line);
                *bytes = lines.join(&b'\n');
            }
        }
        _ => {}
    }
}

/// A scan the readers return must satisfy the invariants the rest of capgrasp assumes.
fn check_invariants(scan: &Scan) -> Result<(), String> {
    let n = scan.points.len();
    if n == 0 {
        return Err("empty scan returned as Ok".into());
    }
    if scan
        .points
        .iter()
        .any(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err("non-finite point returned".into());
    }
    if scan.triangles.iter().flatten().any(|&i| i as usize >= n) {
        return Err("triangle index out of range returned".into());
    }
    if scan.normals.as_ref().is_some_and(|v| v.len() != n)
        || scan.colors.as_ref().is_some_and(|v| v.len() != n)
    {
        return Err("channel length differs from the point count".into());
    }
    Ok(())
}

fn read_all_ways(bytes: &[u8], format: WriteFormat) -> Result<(), String> {
    let small = ReadOptions {
        limits: Limits {
            max_points: 50,
            max_faces: 50,
            max_bytes: 100_000,
            ..Limits::default()
        },
        ..ReadOptions::default()
    };
    let name = format!("f.{}", format.extension());
    for (hint, options) in [
        (Some(name.as_str()), ReadOptions::default()),
        (None, ReadOptions::default()),
        (Some(name.as_str()), small),
    ] {
        let outcome = catch_unwind(AssertUnwindSafe(|| read_bytes(bytes, hint, &options)))
            .map_err(|_| format!("{format:?} reader panicked (hint {hint:?})"))?;
        if let Ok(scan) = outcome {
            check_invariants(&scan).map_err(|e| format!("{format:?}: {e}"))?;
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_files_never_panic(which in 0usize..WriteFormat::ALL.len(), mutations in prop::collection::vec(mutation(), 1..4)) {
        let seeds = seed_files();
        let (format, original) = &seeds[which];
        let mut bytes = original.clone();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        if let Err(e) = read_all_ways(&bytes, *format) {
            return Err(TestCaseError::fail(format!("{e} after {mutations:?}")));
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512), which in 0usize..WriteFormat::ALL.len()) {
        if let Err(e) = read_all_ways(&bytes, WriteFormat::ALL[which]) {
            return Err(TestCaseError::fail(e));
        }
    }
}

#[test]
fn every_truncation_of_every_seed_is_handled() {
    for (format, bytes) in seed_files() {
        for cut in 0..bytes.len() {
            read_all_ways(&bytes[..cut], format).unwrap();
        }
    }
}
