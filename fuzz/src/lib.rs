//! What every fuzz target checks: reading arbitrary bytes returns a valid scan or a typed
//! error. A panic, an abort or an out-of-memory is a bug libFuzzer reports.

use capgrasp_scan::{Format, Limits, ReadOptions, Scan, read_bytes};

/// Limits small enough that the fuzzer explores the "too large" paths quickly and can
/// never make a reader allocate more than a few MB.
const LIMITS: Limits = Limits {
    max_points: 100_000,
    max_faces: 200_000,
    max_bytes: 4_000_000,
    max_decoded_bytes: 16_000_000,
    decoded_bytes_per_input_byte: 3,
    decoded_bytes_floor: 1_000_000,
};

pub fn read(data: &[u8], format: Option<Format>) {
    let hint = format.map(|f| format!("fuzz.{}", f.name().to_ascii_lowercase()));
    let options = ReadOptions {
        format,
        limits: LIMITS,
        drop_non_finite: data.first().is_some_and(|b| b & 1 == 1),
        ..ReadOptions::default()
    };
    if let Ok(scan) = read_bytes(data, hint.as_deref(), &options) {
        check(&scan);
    }
}

fn check(scan: &Scan) {
    let n = scan.points.len();
    assert!(n > 0 && n <= LIMITS.max_points);
    assert!(scan.points.iter().all(|p| p.coords.iter().all(|c| c.is_finite())));
    assert!(scan.triangles.iter().flatten().all(|&i| (i as usize) < n));
    assert!(scan.normals.as_ref().is_none_or(|v| v.len() == n));
    assert!(scan.colors.as_ref().is_none_or(|v| v.len() == n));
}
