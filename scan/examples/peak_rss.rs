//! Peak memory of a parse, per format, for the worst file that can be built at an
//! upload limit: the content that decodes into the most memory per byte (1-byte
//! coordinates, fans of one-byte indices, zero-filled LZF), up to the point and
//! triangle limits, padded with content the reader skips up to the limit.
//!
//! `cargo run -p capgrasp-scan --example peak_rss [--release] -- [LIMIT_MIB]`
//! (default 256). Each file is read by a child process (this program with `--child`)
//! that reports its peak resident set (`VmHWM` in /proc/self/status) before and after
//! the read; the table gives the peak against the file size.

use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use capgrasp_scan::{Limits, ReadOptions, read_path};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--child") {
        child(Path::new(&args[2]));
        return;
    }
    let limit_mib: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(256);
    let size = limit_mib << 20;
    let dir = tempfile::tempdir().expect("temp dir");
    let limits = Limits {
        max_bytes: size,
        ..Limits::default()
    };
    println!(
        "upload limit {limit_mib} MiB; decoded-memory budget at the limit {} MiB",
        limits.decoded_budget(size) >> 20
    );
    println!(
        "| file | size MiB | peak RSS MiB | peak / size | read | result |\n|---|---|---|---|---|---|"
    );
    for (name, build) in FILES {
        let path = dir.path().join(name);
        {
            let mut out = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
            build(&mut out, size, &limits).unwrap();
            out.flush().unwrap();
        }
        let bytes = std::fs::metadata(&path).unwrap().len();
        let out = Command::new(std::env::current_exe().unwrap())
            .arg("--child")
            .arg(&path)
            .arg(size.to_string())
            .output()
            .expect("child runs");
        let report = String::from_utf8_lossy(&out.stdout);
        let mut fields = report.trim().splitn(3, '\t');
        let peak_kib: f64 = fields
            .next()
            .and_then(|v| v.parse().ok())
            .unwrap_or(f64::NAN);
        let secs = fields.next().unwrap_or("?");
        let result = fields.next().unwrap_or("child failed");
        let peak = peak_kib * 1024.0;
        println!(
            "| {name} | {:.0} | {:.0} | {:.2}x | {secs} s | {result} |",
            bytes as f64 / (1 << 20) as f64,
            peak / (1 << 20) as f64,
            peak / bytes as f64,
        );
        std::fs::remove_file(&path).ok();
    }
}

type Build = fn(&mut dyn Write, u64, &Limits) -> std::io::Result<()>;

const FILES: [(&str, Build); 9] = [
    ("ply_binary.ply", ply_binary),
    ("ply_ascii.ply", ply_ascii),
    ("pcd_ascii.pcd", pcd_ascii),
    ("pcd_binary.pcd", pcd_binary),
    ("pcd_binary_compressed.pcd", pcd_compressed),
    ("obj.obj", obj),
    ("stl_binary.stl", stl_binary),
    ("stl_ascii.stl", stl_ascii),
    ("xyz.xyz", xyz),
];

fn child(path: &Path) {
    let size: u64 = std::env::args()
        .nth(3)
        .and_then(|a| a.parse().ok())
        .unwrap();
    let options = ReadOptions {
        limits: Limits {
            max_bytes: size,
            ..Limits::default()
        },
        ..ReadOptions::default()
    };
    let start = Instant::now();
    let result = read_path(path, &options);
    let secs = start.elapsed().as_secs_f64();
    let summary = match &result {
        Ok(scan) => format!(
            "read: {} points, {} triangles",
            scan.points.len(),
            scan.triangles.len()
        ),
        Err(e) => format!("refused: {e}"),
    };
    println!("{}\t{secs:.1}\t{summary}", vm_hwm_kib());
}

fn vm_hwm_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// Write `n` bytes of `unit` repeated (cut to length).
fn fill(out: &mut dyn Write, unit: &[u8], n: u64) -> std::io::Result<()> {
    let block: Vec<u8> = unit.iter().copied().cycle().take(1 << 16).collect();
    let mut left = n;
    while left > 0 {
        let k = left.min(block.len() as u64 - (block.len() % unit.len()) as u64);
        out.write_all(&block[..k as usize])?;
        left -= k;
    }
    Ok(())
}

/// Corners of the fan that gives `limits.max_faces` triangles.
fn fan_corners(limits: &Limits) -> u64 {
    limits.max_faces as u64 + 2
}

// PLY, binary: 10 M vertices of 1-byte x y z, normals and colours (9 bytes, 27
// decoded), one face of 20 M one-byte indices, a skipped element to fill the file.
fn ply_binary(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let n = limits.max_points as u64;
    let corners = fan_corners(limits);
    let head = |pad: u64| {
        format!(
            "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty char x\nproperty char y\nproperty char z\nproperty char nx\nproperty char ny\nproperty char nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uint uchar vertex_indices\nelement pad {pad}\nproperty uchar v\nend_header\n"
        )
    };
    let fixed = head(0).len() as u64 + n * 9 + 4 + corners;
    // Room for the pad count's digits in the header.
    let pad = size.saturating_sub(fixed + 24);
    out.write_all(head(pad).as_bytes())?;
    fill(out, &[1, 2, 3, 0, 0, 1, 200, 100, 50], n * 9)?;
    out.write_all(&(corners as u32).to_le_bytes())?;
    fill(out, &[0, 1, 2], corners)?;
    fill(out, &[0], pad)
}

// PLY, ascii: the same counts as text ("1 2 3 0 0 1 9 9 9" per vertex, "0 1 2 ..." for
// the fan), then a skipped element of "0" tokens.
fn ply_ascii(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let n = limits.max_points as u64;
    let corners = fan_corners(limits);
    let vertex = b"1 2 3 0 0 1 9 9 9\n";
    let fan_head = format!("{corners}");
    let head = |pad: u64| {
        format!(
            "ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uint int vertex_indices\nelement pad {pad}\nproperty uchar v\nend_header\n"
        )
    };
    let fixed =
        head(0).len() as u64 + n * vertex.len() as u64 + fan_head.len() as u64 + corners * 2 + 1;
    let pad = size.saturating_sub(fixed + 16) / 2;
    out.write_all(head(pad).as_bytes())?;
    fill(out, vertex, n * vertex.len() as u64)?;
    out.write_all(fan_head.as_bytes())?;
    fill(out, b" 0 1 2", corners * 2)?;
    out.write_all(b"\n")?;
    fill(out, b"0\n", pad * 2)
}

// PCD, ascii: 10 M points of x y z, normals and rgb, plus a skipped field whose COUNT
// fills the file.
fn pcd_ascii(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let n = limits.max_points as u64;
    let per_point = (size - 512) / n;
    // "1 2 3 0 0 1 9 " is 14 bytes; each pad value "0 " is 2.
    let pad = ((per_point.saturating_sub(15)) / 2).max(1);
    write!(
        out,
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z normal_x normal_y normal_z rgb pad\nSIZE 4 4 4 4 4 4 4 4\nTYPE F F F F F F U F\nCOUNT 1 1 1 1 1 1 1 {pad}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n"
    )?;
    let mut line = b"1 2 3 0 0 1 9".to_vec();
    for _ in 0..pad {
        line.extend_from_slice(b" 0");
    }
    line.push(b'\n');
    fill(out, &line, n * line.len() as u64)
}

// PCD, binary: 10 M points of 1-byte x y z and normals and a 4-byte rgb (10 bytes, 27
// decoded), plus a skipped field that fills the file.
fn pcd_binary(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let n = limits.max_points as u64;
    let pad = ((size - 512) / n).saturating_sub(10).max(1);
    write!(
        out,
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z normal_x normal_y normal_z rgb pad\nSIZE 1 1 1 1 1 1 4 1\nTYPE I I I I I I U U\nCOUNT 1 1 1 1 1 1 1 {pad}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )?;
    let mut row = vec![1u8, 2, 3, 0, 0, 1, 9, 9, 9, 0];
    row.extend(std::iter::repeat_n(0u8, pad as usize));
    fill(out, &row, n * row.len() as u64)
}

// PCD, binary_compressed: 10 M points of 40 bytes (x y z, normals, rgb, 3 floats of
// padding), all zero, as LZF back-references (a 400 MB block from 4.5 MB), so that
// block and decoded points together reach the budget; trailing bytes fill the file.
fn pcd_compressed(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let n = limits.max_points as u64;
    let point_size = 40u64;
    let unpacked = n * point_size;
    write!(
        out,
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z normal_x normal_y normal_z rgb pad\nSIZE 4 4 4 4 4 4 4 4\nTYPE F F F F F F U F\nCOUNT 1 1 1 1 1 1 1 3\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary_compressed\n"
    )?;
    let mut lzf = vec![0u8, 0u8];
    let mut made = 1u64;
    while made < unpacked {
        let len = (unpacked - made).min(264);
        if len >= 9 {
            lzf.extend_from_slice(&[7 << 5, (len - 9) as u8, 0]);
        } else if len >= 3 {
            lzf.extend_from_slice(&[((len - 2) as u8) << 5, 0]);
        } else {
            lzf.push(len as u8 - 1);
            lzf.extend(std::iter::repeat_n(0u8, len as usize));
        }
        made += len;
    }
    out.write_all(&(lzf.len() as u32).to_le_bytes())?;
    out.write_all(&(unpacked as u32).to_le_bytes())?;
    out.write_all(&lzf)?;
    fill(out, &[0], size.saturating_sub(lzf.len() as u64 + 600))
}

// OBJ: 10 M coloured vertices, one normal, one face of 20 M corners (2 bytes each),
// comment lines to fill the file.
fn obj(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let n = limits.max_points as u64;
    let corners = fan_corners(limits);
    let vertex = b"v 1 2 3 1 0 0\n";
    fill(out, vertex, n * vertex.len() as u64)?;
    out.write_all(b"vn 0 0 1\nf")?;
    fill(out, b" 1 2 3", corners * 2)?;
    out.write_all(b"\n")?;
    let used = n * vertex.len() as u64 + 10 + corners * 2 + 1;
    let comment = format!("#{}\n", "x".repeat(1000));
    let left = size.saturating_sub(used);
    fill(out, comment.as_bytes(), left - left % comment.len() as u64)
}

// STL, binary: as many triangles as fit, every vertex distinct (nothing to merge).
fn stl_binary(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let count = ((size - 84) / 50).min(limits.max_faces as u64);
    out.write_all(&[0u8; 80])?;
    out.write_all(&(count as u32).to_le_bytes())?;
    let mut buf = Vec::with_capacity(50 << 12);
    for t in 0..count {
        buf.extend_from_slice(&[0u8; 12]);
        for k in 0..3u64 {
            let c = (t * 3 + k) as f32;
            for v in [c, c * 0.5, 1.0] {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        buf.extend_from_slice(&[0, 0]);
        if buf.len() >= 50 << 12 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)
}

// STL, ascii: the shortest facets with distinct vertices that fit.
fn stl_ascii(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    out.write_all(b"solid s\n")?;
    let mut written = 8u64;
    let mut t = 0u64;
    let mut facet = String::new();
    while t < limits.max_faces as u64 {
        facet.clear();
        facet.push_str("facet normal 0 0 0 outer loop");
        for k in 0..3 {
            facet.push_str(&format!(" vertex {} 0 0", t * 3 + k));
        }
        facet.push_str(" endloop endfacet\n");
        if written + facet.len() as u64 + 16 > size {
            break;
        }
        out.write_all(facet.as_bytes())?;
        written += facet.len() as u64;
        t += 1;
    }
    out.write_all(b"endsolid s\n")
}

// XYZ: 10 M points with normals and colours (18 bytes, 27 decoded), comment lines to
// fill the file.
fn xyz(out: &mut dyn Write, size: u64, limits: &Limits) -> std::io::Result<()> {
    let n = limits.max_points as u64;
    let line = b"1 2 3 0 0 1 9 9 9\n";
    fill(out, line, n * line.len() as u64)?;
    let comment = format!("#{}\n", "x".repeat(1000));
    let left = size.saturating_sub(n * line.len() as u64);
    fill(out, comment.as_bytes(), left - left % comment.len() as u64)
}
