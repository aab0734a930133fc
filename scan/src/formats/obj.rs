//! Wavefront OBJ, read and written by hand: positions, faces fan-triangulated, per-vertex
//! normals (scattered from `vn` indices) and colours when present. Read in passes that
//! count first, so a polygon of millions of corners is refused before anything is
//! allocated (`tobj` kept 24 bytes per corner and triangulated before any limit).

use std::io::Write;

use nalgebra::{Point3, Vector3};

use crate::read::{Budget, RawScan};
use crate::{Encoding, Format, Limits, Scan, ScanError};

const F: Format = Format::Obj;

/// Text whose first meaningful lines are OBJ statements.
pub(crate) fn looks_like(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(4096)];
    let Ok(text) =
        std::str::from_utf8(head).or_else(|e| std::str::from_utf8(&head[..e.valid_up_to()]))
    else {
        return false;
    };
    let mut statements = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .peekable();
    statements.peek().is_some()
        && statements.take(8).all(|l| {
            let word = l.split_whitespace().next().unwrap_or("");
            matches!(
                word,
                "v" | "vn" | "vt" | "vp" | "f" | "o" | "g" | "s" | "mtllib" | "usemtl" | "l" | "p"
            )
        })
}

/// The words of one line (any ASCII whitespace separates them).
fn words(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace())
        .filter(|w| !w.is_empty())
}

fn lines(bytes: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    bytes.split(|&b| b == b'\n').enumerate()
}

fn text(w: &[u8]) -> String {
    String::from_utf8_lossy(w).into_owned()
}

/// What a first pass over the file finds, before anything is allocated.
#[derive(Debug, Default)]
struct Counts {
    /// `v`, `vt`, `vn` statements.
    elements: [u64; 3],
    /// Every `v` has colours (`v x y z r g b`).
    colors: bool,
    triangles: u64,
}

fn count(bytes: &[u8], limits: &Limits) -> Result<Counts, ScanError> {
    let mut counts = Counts {
        colors: true,
        ..Counts::default()
    };
    for (_, line) in lines(bytes) {
        let mut w = words(line);
        match w.next() {
            Some(b"v") => {
                counts.elements[0] += 1;
                if counts.elements[0] > limits.max_points as u64 {
                    return Err(ScanError::TooLarge {
                        format: F,
                        what: "vertices",
                        count: counts.elements[0],
                        limit: limits.max_points as u64,
                    });
                }
                counts.colors &= w.count() >= 6;
            }
            Some(b"vt") => counts.elements[1] += 1,
            Some(b"vn") => counts.elements[2] += 1,
            Some(b"f") => {
                // A polygon of n corners becomes n - 2 triangles (fan triangulation).
                counts.triangles += (w.count() as u64).saturating_sub(2);
                if counts.triangles > limits.max_faces as u64 {
                    return Err(ScanError::TooLarge {
                        format: F,
                        what: "triangles (after splitting polygons)",
                        count: counts.triangles,
                        limit: limits.max_faces as u64,
                    });
                }
            }
            _ => {}
        }
    }
    counts.colors &= counts.elements[0] > 0;
    Ok(counts)
}

/// Read an OBJ in three passes over the text: count (and check the counts against the
/// limits and the memory budget), read `v` and `vn`, read the faces. Faces are
/// fan-triangulated as they are read; nothing grows past what the first pass counted.
pub(crate) fn read(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    let counts = count(bytes, limits)?;
    let [nv, _, nn] = counts.elements;
    let mesh = counts.triangles > 0;
    let normals_wanted = if mesh { nn > 0 } else { nn == nv && nn > 0 };
    // Scratch: the `vn` list of a mesh (scattered onto vertices) and a vertex renumbering.
    let scratch = if mesh { nn * 12 + nv * 4 } else { 0 };
    Budget::new(F, bytes.len(), limits).check_scan(
        nv,
        normals_wanted,
        counts.colors,
        counts.triangles,
        scratch,
    )?;
    let (points, colors, vn) = read_vertices(bytes, &counts, normals_wanted)?;
    let mut raw = RawScan {
        points,
        encoding: Some(Encoding::Ascii),
        ..RawScan::default()
    };
    if counts.colors {
        raw.colors = Some(colors);
    }
    if !mesh {
        // A point cloud saved as OBJ: vertices (and their normals, in order) only.
        if normals_wanted {
            raw.normals = Some(vn);
        }
        return Ok(raw);
    }
    let mut normals = normals_wanted.then(|| vec![Vector3::zeros(); nv as usize]);
    raw.triangles = read_faces(bytes, &counts, &vn, normals.as_deref_mut())?;
    drop(vn);
    raw.normals = normals;
    drop_unreferenced(&mut raw);
    Ok(raw)
}

fn number(w: &[u8], line_no: usize, line: &[u8]) -> Result<f32, ScanError> {
    std::str::from_utf8(w)
        .ok()
        .and_then(|t| t.parse::<f32>().ok())
        .ok_or_else(|| {
            ScanError::malformed(
                F,
                format!(
                    "line {}: '{}' has a value that is not a number",
                    line_no + 1,
                    text(line.trim_ascii())
                ),
            )
        })
}

/// `v` positions (and colours), and the `vn` list.
#[allow(clippy::type_complexity)]
fn read_vertices(
    bytes: &[u8],
    counts: &Counts,
    normals_wanted: bool,
) -> Result<(Vec<Point3<f32>>, Vec<[u8; 3]>, Vec<Vector3<f32>>), ScanError> {
    let [nv, _, nn] = counts.elements;
    let mut points = Vec::with_capacity(nv as usize);
    let mut colors = Vec::with_capacity(if counts.colors { nv as usize } else { 0 });
    let mut vn = Vec::with_capacity(if normals_wanted { nn as usize } else { 0 });
    let mut values = [0f32; 6];
    for (line_no, line) in lines(bytes) {
        let mut w = words(line);
        let kind = w.next();
        let is_v = kind == Some(b"v");
        if !(is_v || (kind == Some(b"vn") && normals_wanted)) {
            continue;
        }
        let mut k = 0;
        for word in w {
            let v = number(word, line_no, line)?;
            if k < values.len() {
                values[k] = v;
            }
            k += 1;
        }
        if k < 3 {
            return Err(ScanError::malformed(
                F,
                format!(
                    "line {}: '{}' needs 3 coordinates",
                    line_no + 1,
                    text(line.trim_ascii())
                ),
            ));
        }
        if is_v {
            points.push(Point3::new(values[0], values[1], values[2]));
            if counts.colors {
                colors.push([
                    unit_to_byte(values[3]),
                    unit_to_byte(values[4]),
                    unit_to_byte(values[5]),
                ]);
            }
        } else {
            vn.push(Vector3::new(values[0], values[1], values[2]));
        }
    }
    Ok((points, colors, vn))
}

/// The triangles of every `f` statement, with each corner's `vn` scattered onto its
/// vertex when `normals` is given. OBJ indices are 1-based; negative ones count back
/// from the last element of that kind read so far.
fn read_faces(
    bytes: &[u8],
    counts: &Counts,
    vn: &[Vector3<f32>],
    mut normals: Option<&mut [Vector3<f32>]>,
) -> Result<Vec<[u32; 3]>, ScanError> {
    let total = counts.elements.map(|n| n as i64);
    let mut triangles = Vec::with_capacity(counts.triangles as usize);
    let mut seen = [0i64; 3];
    let mut face = 0u64;
    for (line_no, line) in lines(bytes) {
        let mut w = words(line);
        let kind = match w.next() {
            Some(b"v") => 0,
            Some(b"vt") => 1,
            Some(b"vn") => 2,
            Some(b"f") => 3,
            _ => continue,
        };
        if kind < 3 {
            seen[kind] += 1;
            continue;
        }
        if words(line).count() < 4 {
            // `f` with one or two corners is a point or a line, not a face.
            continue;
        }
        let (mut first, mut prev) = (0u32, 0u32);
        for (k, corner) in w.enumerate() {
            let mut vertex = None;
            let mut normal = None;
            for (part_kind, part) in corner.split(|&b| b == b'/').take(3).enumerate() {
                if part.is_empty() {
                    continue;
                }
                let index = std::str::from_utf8(part)
                    .ok()
                    .and_then(|t| t.parse::<i64>().ok())
                    .ok_or_else(|| {
                        ScanError::malformed(
                            F,
                            format!(
                                "line {}: '{}' is not a face corner (v, v/vt, v//vn or v/vt/vn)",
                                line_no + 1,
                                text(corner)
                            ),
                        )
                    })?;
                let resolved = if index < 0 {
                    seen[part_kind].saturating_add(index).saturating_add(1)
                } else {
                    index
                };
                if !(resolved >= 1 && resolved <= total[part_kind]) {
                    return Err(if part_kind == 0 {
                        ScanError::IndexOutOfRange {
                            format: F,
                            face,
                            index,
                            vertices: total[0] as u64,
                        }
                    } else {
                        let what = ["vertex", "texture coordinate", "normal"][part_kind];
                        ScanError::malformed(
                            F,
                            format!(
                                "line {}: 'f' refers to {what} {index}, but the file has {} of them",
                                line_no + 1,
                                total[part_kind]
                            ),
                        )
                    });
                }
                match part_kind {
                    0 => vertex = Some((resolved - 1) as u32),
                    2 => normal = Some((resolved - 1) as usize),
                    _ => {}
                }
            }
            let v = vertex.ok_or_else(|| {
                ScanError::malformed(
                    F,
                    format!(
                        "line {}: face corner '{}' has no vertex index",
                        line_no + 1,
                        text(corner)
                    ),
                )
            })?;
            if let Some(normals) = normals.as_deref_mut() {
                // A corner without its own `vn` takes the normal of the same number
                // when the file has one per vertex.
                let n = normal.or((vn.len() == normals.len()).then_some(v as usize));
                if let Some(n) = n.and_then(|n| vn.get(n)) {
                    normals[v as usize] = *n;
                }
            }
            match k {
                0 => first = v,
                1 => {}
                _ => triangles.push([first, prev, v]),
            }
            prev = v;
        }
        face += 1;
    }
    Ok(triangles)
}

/// Keep only the vertices some triangle uses (as tobj did), renumbering the triangles.
fn drop_unreferenced(raw: &mut RawScan) {
    let mut new_index = vec![u32::MAX; raw.points.len()];
    for t in &raw.triangles {
        for &v in t {
            new_index[v as usize] = 0;
        }
    }
    if new_index.iter().all(|&i| i == 0) {
        return;
    }
    let mut next = 0;
    for slot in &mut new_index {
        if *slot == 0 {
            *slot = next;
            next += 1;
        }
    }
    for t in &mut raw.triangles {
        *t = t.map(|v| new_index[v as usize]);
    }
    let keep = |i: &mut usize| {
        let k = new_index[*i] != u32::MAX;
        *i += 1;
        k
    };
    let mut i = 0;
    raw.points.retain(|_| keep(&mut i));
    if let Some(ns) = &mut raw.normals {
        let mut i = 0;
        ns.retain(|_| keep(&mut i));
    }
    if let Some(cs) = &mut raw.colors {
        let mut i = 0;
        cs.retain(|_| keep(&mut i));
    }
}

fn unit_to_byte(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

pub(crate) fn write(scan: &Scan, out: &mut dyn Write) -> std::io::Result<()> {
    writeln!(out, "# written by capgrasp; units: metres")?;
    for (i, p) in scan.points.iter().enumerate() {
        match &scan.colors {
            Some(cs) => {
                let [r, g, b] = cs[i].map(|c| c as f32 / 255.0);
                writeln!(out, "v {} {} {} {r} {g} {b}", p.x, p.y, p.z)?
            }
            None => writeln!(out, "v {} {} {}", p.x, p.y, p.z)?,
        }
    }
    if let Some(ns) = &scan.normals {
        for n in ns {
            writeln!(out, "vn {} {} {}", n.x, n.y, n.z)?;
        }
    }
    for t in &scan.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        if scan.normals.is_some() {
            writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}")?;
        } else {
            writeln!(out, "f {a} {b} {c}")?;
        }
    }
    Ok(())
}
