//! The corpus of malformed files in tests/malformed/: each must fail with the error kind
//! and message listed in expected.txt, and none may panic.

use std::path::Path;

use capgrasp_scan::{ErrorKind, ReadOptions, read_bytes, read_path};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/malformed");

#[test]
fn every_malformed_file_fails_with_its_expected_error() {
    let manifest = std::fs::read_to_string(Path::new(DIR).join("expected.txt")).unwrap();
    let mut checked = 0;
    let mut failures = Vec::new();
    for line in manifest
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let parts: Vec<&str> = line.split('|').map(str::trim).collect();
        let [name, kind, text] = parts[..] else {
            panic!("bad manifest line: {line}")
        };
        let kind = ErrorKind::parse(kind).unwrap_or_else(|| panic!("unknown kind in: {line}"));
        let path = Path::new(DIR).join(name);
        for result in [
            read_path(&path, &ReadOptions::default()),
            read_bytes(
                &std::fs::read(&path).unwrap(),
                Some(name),
                &ReadOptions::default(),
            ),
        ] {
            match result {
                Ok(scan) => failures.push(format!(
                    "{name}: read {} points instead of failing",
                    scan.points.len()
                )),
                Err(e) if e.kind() != kind || !e.to_string().contains(text) => {
                    failures.push(format!(
                        "{name}: expected {kind:?} containing '{text}', got {:?}: {e}",
                        e.kind()
                    ))
                }
                Err(_) => {}
            }
        }
        checked += 1;
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(checked >= 40, "only {checked} files in the corpus");
}

#[test]
fn every_file_in_the_folder_is_listed() {
    let manifest = std::fs::read_to_string(Path::new(DIR).join("expected.txt")).unwrap();
    for entry in std::fs::read_dir(DIR).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name != "expected.txt" {
            assert!(
                manifest
                    .lines()
                    .any(|l| l.starts_with(&format!("{name} |"))),
                "{name} not in expected.txt"
            );
        }
    }
}

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let err = read_path(Path::new("/nonexistent/cloud.ply"), &ReadOptions::default()).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Io);
    assert!(err.to_string().contains("/nonexistent/cloud.ply"), "{err}");
}

#[test]
fn the_byte_limit_is_checked_before_parsing() {
    let bytes = std::fs::read(Path::new(DIR).join("ply_ascii_short.ply")).unwrap();
    let mut options = ReadOptions::default();
    options.limits.max_bytes = 10;
    let err = read_bytes(&bytes, None, &options).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::TooLarge, "{err}");
    let err = read_path(&Path::new(DIR).join("ply_ascii_short.ply"), &options).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::TooLarge, "{err}");
}

#[test]
fn invalid_scales_are_rejected() {
    for scale in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err =
            read_bytes(b"0 0 0\n", Some("a.xyz"), &ReadOptions::with_scale(scale)).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidScale);
    }
}
