//! Small files built to make a parser allocate far more than their size (one huge face
//! list, one giant OBJ polygon, an LZF block that expands a thousandfold) are refused
//! with a clear error before the memory is taken: a counting allocator measures the
//! peak a read adds. Also: scales that would make coordinates infinite are refused.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use capgrasp_scan::{ErrorKind, Limits, ReadOptions, ScanError, read_bytes};

struct Counting;

static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::SeqCst) + layout.size();
            PEAK.fetch_max(now, Ordering::SeqCst);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), Ordering::SeqCst);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            // Counted as if old and new were both held for a moment (a moving realloc).
            let now = CURRENT.fetch_add(new_size, Ordering::SeqCst) + new_size;
            PEAK.fetch_max(now, Ordering::SeqCst);
            CURRENT.fetch_sub(layout.size(), Ordering::SeqCst);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Tests in this file run one at a time, so the peak belongs to one read.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The read's result and the most bytes it held at once above what was allocated
/// before it started.
fn measured(
    bytes: &[u8],
    name: &str,
    options: &ReadOptions,
) -> (Result<capgrasp_scan::Scan, ScanError>, usize) {
    let base = CURRENT.load(Ordering::SeqCst);
    PEAK.store(base, Ordering::SeqCst);
    let result = read_bytes(bytes, Some(name), options);
    let peak = PEAK.load(Ordering::SeqCst).saturating_sub(base);
    (result, peak)
}

const MIB: usize = 1 << 20;

/// A binary PLY with three vertices and one face of `corners` one-byte indices.
fn ply_one_face(corners: u32) -> Vec<u8> {
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint uchar vertex_indices\nend_header\n".to_vec();
    for v in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]] {
        for c in v {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    b.extend_from_slice(&corners.to_le_bytes());
    b.extend((0..corners).map(|i| (i % 3) as u8));
    b
}

fn ply_ascii_one_face(corners: usize) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n{corners}"
    )
    .into_bytes();
    for i in 0..corners {
        b.extend_from_slice([b" 0", b" 1", b" 2"][i % 3]);
    }
    b.push(b'\n');
    b
}

fn obj_one_polygon(corners: usize) -> Vec<u8> {
    let mut b = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf".to_vec();
    for i in 0..corners {
        b.extend_from_slice([b" 1", b" 2", b" 3"][i % 3]);
    }
    b.push(b'\n');
    b
}

/// A PCD binary_compressed of `points` points of `pad` extra floats each, whose LZF
/// block is one zero byte repeated by back-references of 264 bytes (3 bytes each).
fn pcd_lzf_bomb(points: u64, pad: usize) -> Vec<u8> {
    let point_size = 12 + 4 * pad as u64;
    let unpacked = points * point_size;
    let mut lzf = vec![0u8, 0u8]; // a literal run of one zero byte
    let mut out = 1u64;
    while out < unpacked {
        let len = (unpacked - out).min(264);
        if len >= 9 {
            // length 7 + extension byte, offset 1
            lzf.extend_from_slice(&[7 << 5, (len - 9) as u8, 0]);
        } else if len >= 3 {
            lzf.extend_from_slice(&[((len - 2) as u8) << 5, 0]);
        } else {
            lzf.extend_from_slice(&[len as u8 - 1]);
            lzf.extend(std::iter::repeat_n(0u8, len as usize));
        }
        out += len;
    }
    let mut b = format!(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z pad\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 {pad}\nWIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA binary_compressed\n"
    )
    .into_bytes();
    b.extend_from_slice(&(lzf.len() as u32).to_le_bytes());
    b.extend_from_slice(&(unpacked as u32).to_le_bytes());
    b.extend_from_slice(&lzf);
    b
}

/// Limits whose budget is small enough to test quickly: 1 MiB plus 3x the file.
fn small_budget() -> ReadOptions {
    ReadOptions {
        limits: Limits {
            max_faces: 1_000_000,
            decoded_bytes_floor: MIB as u64,
            ..Limits::default()
        },
        ..ReadOptions::default()
    }
}

fn assert_memory_refusal(e: &ScanError, format: &str) {
    assert_eq!(e.kind(), ErrorKind::TooLarge, "{e}");
    let msg = e.to_string();
    assert!(
        matches!(e, ScanError::TooMuchMemory { .. }) && msg.starts_with(format),
        "{msg}"
    );
    assert!(msg.contains("bytes of memory once decoded"), "{msg}");
}

#[test]
fn ply_with_one_huge_face_list_is_refused_before_allocating() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // 25 M corners: 23 M triangles, over the default 20 M limit, from a 25 MB file.
    let file = ply_one_face(25_000_000);
    let (r, peak) = measured(&file, "bomb.ply", &ReadOptions::default());
    let e = r.unwrap_err();
    assert!(
        matches!(
            e,
            ScanError::TooLarge {
                count: 24_999_998,
                limit: 20_000_000,
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("triangles (after splitting polygons)"),
        "{e}"
    );
    assert!(peak < MIB, "the refusal allocated {peak} bytes");

    // Under the triangle limit but over the memory budget: 400 k triangles (4.8 MB)
    // from a 400 kB file.
    let file = ply_one_face(400_000);
    let (r, peak) = measured(&file, "bomb.ply", &small_budget());
    assert_memory_refusal(&r.unwrap_err(), "PLY");
    assert!(peak < MIB, "the refusal allocated {peak} bytes");
}

#[test]
fn ascii_ply_with_one_huge_face_list_is_refused_before_allocating() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let file = ply_ascii_one_face(300_000);
    let (r, peak) = measured(&file, "bomb.ply", &small_budget());
    assert_memory_refusal(&r.unwrap_err(), "PLY");
    assert!(peak < MIB, "the refusal allocated {peak} bytes");
}

#[test]
fn a_fan_within_the_budget_is_read_with_exact_allocations() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let file = ply_one_face(50_000);
    let (r, peak) = measured(&file, "fan.ply", &small_budget());
    let scan = r.unwrap();
    assert_eq!(scan.triangles.len(), 49_998);
    // Triangles (600 kB) and three points, reserved once: no doubling growth.
    assert!(peak < 49_998 * 12 + 64 * 1024, "peak {peak}");
}

#[test]
fn obj_with_one_giant_polygon_is_refused_before_allocating() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // Over the triangle limit.
    let file = obj_one_polygon(1_200_000);
    let (r, peak) = measured(&file, "bomb.obj", &small_budget());
    let e = r.unwrap_err();
    assert!(
        matches!(
            e,
            ScanError::TooLarge {
                limit: 1_000_000,
                ..
            }
        ),
        "{e}"
    );
    assert!(peak < MIB, "the refusal allocated {peak} bytes");
    // Under it, over the memory budget.
    let file = obj_one_polygon(400_000);
    let (r, peak) = measured(&file, "bomb.obj", &small_budget());
    assert_memory_refusal(&r.unwrap_err(), "OBJ");
    assert!(peak < MIB, "the refusal allocated {peak} bytes");
    // A small polygon is fan-triangulated as before.
    let (r, _) = measured(&obj_one_polygon(6), "hexagon.obj", &small_budget());
    assert_eq!(
        r.unwrap().triangles,
        vec![[0, 1, 2], [0, 2, 0], [0, 0, 1], [0, 1, 2]]
    );
}

#[test]
fn pcd_whose_lzf_block_expands_hugely_is_refused_before_decompressing() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // 1 M points of 412 bytes: a 412 MB block from a file of under 5 MB.
    let file = pcd_lzf_bomb(1_000_000, 100);
    assert!(file.len() < 5 * MIB, "{}", file.len());
    let (r, peak) = measured(&file, "bomb.pcd", &ReadOptions::default());
    assert_memory_refusal(&r.unwrap_err(), "PCD");
    assert!(peak < MIB, "the refusal allocated {peak} bytes");
    // The same construction within the budget decodes.
    let file = pcd_lzf_bomb(10_000, 2);
    let (r, _) = measured(&file, "small.pcd", &ReadOptions::default());
    assert_eq!(r.unwrap().points.len(), 10_000);
}

#[test]
fn the_budget_is_a_multiple_of_the_file_size_with_a_cap() {
    let l = Limits::default();
    assert_eq!(l.decoded_budget(0), 64 << 20);
    assert_eq!(l.decoded_budget(10 << 20), (64 << 20) + 3 * (10 << 20));
    assert_eq!(l.decoded_budget(256 << 20), 640 << 20);
    assert_eq!(l.decoded_budget(u64::MAX), 640 << 20);
}

#[test]
fn a_scale_that_makes_coordinates_infinite_is_refused() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let file = b"0 0 0\n10 2 3\n4 5 6\n";
    let e = read_bytes(file, Some("c.xyz"), &ReadOptions::with_scale(1e38)).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidScale, "{e}");
    assert!(e.to_string().contains("scale 1e38 makes point 1"), "{e}");
    assert!(e.to_string().contains("infinite"), "{e}");
    // Not an f32 (1e-50 would collapse every point onto the origin), or not positive.
    for scale in [1e300, 1e-50, 0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = read_bytes(file, Some("c.xyz"), &ReadOptions::with_scale(scale)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidScale, "{scale}: {e}");
    }
    let scan = read_bytes(file, Some("c.xyz"), &ReadOptions::with_scale(1e30)).unwrap();
    assert!((scan.points[2].z / 6e30 - 1.0).abs() < 1e-6);
    let e = read_bytes(file, Some("c.xyz"), &ReadOptions::with_scale(1e300)).unwrap_err();
    assert!(e.to_string().contains("invalid scale 1e300"), "{e}");
    // `scale_by` refuses without touching the scan.
    let mut scan = read_bytes(file, Some("c.xyz"), &ReadOptions::default()).unwrap();
    assert!(scan.scale_by(1e38).is_err());
    assert_eq!(scan.points[2].z, 6.0);
    assert_eq!(scan.scale, 1.0);
}
