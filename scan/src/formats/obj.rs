//! Wavefront OBJ, read with `tobj` (positions, faces fan-triangulated, per-vertex
//! normals and colours when present) and written by hand.

use std::io::Write;

use nalgebra::{Point3, Vector3};

use crate::read::RawScan;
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

pub(crate) fn read(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    // tobj has no header to check sizes against: bound the work by counting lines.
    let vertex_lines = bytes
        .split(|&b| b == b'\n')
        .filter(|l| l.starts_with(b"v "))
        .count();
    if vertex_lines > limits.max_points {
        return Err(ScanError::TooLarge {
            format: F,
            what: "vertices",
            count: vertex_lines as u64,
            limit: limits.max_points as u64,
        });
    }
    check_indices(bytes)?;
    let options = load_options();
    let mut reader = std::io::Cursor::new(bytes);
    // Materials are irrelevant to grasping; never touch the file system for them.
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| match e {
        tobj::LoadError::FaceVertexOutOfBounds => {
            ScanError::malformed(F, "a face refers to a vertex that does not exist")
        }
        other => ScanError::malformed(F, format!("{other} (the file is not valid OBJ)")),
    })?;
    let mut raw = RawScan {
        encoding: Some(Encoding::Ascii),
        ..RawScan::default()
    };
    let all_normals = !models.is_empty() && models.iter().all(|m| !m.mesh.normals.is_empty());
    let all_colors = !models.is_empty()
        && models.iter().all(|m| {
            !m.mesh.vertex_color.is_empty() && m.mesh.vertex_color.len() == m.mesh.positions.len()
        });
    let mut normals = Vec::new();
    let mut colors = Vec::new();
    for model in &models {
        let mesh = &model.mesh;
        let offset = raw.points.len();
        let count = mesh.positions.len() / 3;
        if offset + count > limits.max_points {
            return Err(ScanError::TooLarge {
                format: F,
                what: "vertices",
                count: (offset + count) as u64,
                limit: limits.max_points as u64,
            });
        }
        raw.points.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|c| Point3::new(c[0], c[1], c[2])),
        );
        for (face, t) in mesh.indices.chunks_exact(3).enumerate() {
            if let Some(&bad) = t.iter().find(|&&i| i as usize >= count) {
                return Err(ScanError::IndexOutOfRange {
                    format: F,
                    face: (raw.triangles.len() + face) as u64,
                    index: bad as i64 + 1,
                    vertices: count as u64,
                });
            }
        }
        raw.triangles.extend(mesh.indices.chunks_exact(3).map(|t| {
            [
                t[0] + offset as u32,
                t[1] + offset as u32,
                t[2] + offset as u32,
            ]
        }));
        if raw.triangles.len() > limits.max_faces {
            return Err(ScanError::TooLarge {
                format: F,
                what: "triangles",
                count: raw.triangles.len() as u64,
                limit: limits.max_faces as u64,
            });
        }
        if all_normals {
            // OBJ indexes normals separately from positions; scatter them onto vertices.
            let mut per_vertex = vec![Vector3::zeros(); count];
            let idx: &[u32] = if mesh.normal_indices.is_empty() {
                &mesh.indices
            } else {
                &mesh.normal_indices
            };
            for (&v, &n) in mesh.indices.iter().zip(idx) {
                let n = n as usize * 3;
                if let (Some(slot), Some(c)) =
                    (per_vertex.get_mut(v as usize), mesh.normals.get(n..n + 3))
                {
                    *slot = Vector3::new(c[0], c[1], c[2]);
                }
            }
            normals.extend(per_vertex);
        }
        if all_colors {
            colors.extend(
                mesh.vertex_color
                    .chunks_exact(3)
                    .map(|c| [unit_to_byte(c[0]), unit_to_byte(c[1]), unit_to_byte(c[2])]),
            );
        }
    }
    if all_normals {
        raw.normals = Some(normals);
    }
    if all_colors {
        raw.colors = Some(colors);
    }
    if raw.triangles.is_empty() {
        // A point cloud saved as OBJ: vertices without faces, which tobj drops.
        return read_vertices_only(bytes);
    }
    Ok(raw)
}

/// `v x y z [r g b]` and `vn x y z` lines of a face-less OBJ.
fn read_vertices_only(bytes: &[u8]) -> Result<RawScan, ScanError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        ScanError::malformed(
            F,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.valid_up_to()
            ),
        )
    })?;
    let mut raw = RawScan {
        encoding: Some(Encoding::Ascii),
        ..RawScan::default()
    };
    let mut normals = Vec::new();
    let mut colors = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let kind = words.next();
        if kind != Some("v") && kind != Some("vn") {
            continue;
        }
        let values: Result<Vec<f32>, _> = words.map(str::parse::<f32>).collect();
        let values = values.map_err(|_| {
            ScanError::malformed(
                F,
                format!(
                    "line {}: '{line}' has a value that is not a number",
                    line_no + 1
                ),
            )
        })?;
        if values.len() < 3 {
            return Err(ScanError::malformed(
                F,
                format!("line {}: '{line}' needs 3 coordinates", line_no + 1),
            ));
        }
        if kind == Some("v") {
            raw.points
                .push(Point3::new(values[0], values[1], values[2]));
            if values.len() >= 6 {
                colors.push([
                    unit_to_byte(values[3]),
                    unit_to_byte(values[4]),
                    unit_to_byte(values[5]),
                ]);
            }
        } else {
            normals.push(Vector3::new(values[0], values[1], values[2]));
        }
    }
    if !normals.is_empty() && normals.len() == raw.points.len() {
        raw.normals = Some(normals);
    }
    if !colors.is_empty() && colors.len() == raw.points.len() {
        raw.colors = Some(colors);
    }
    Ok(raw)
}

/// Triangulated faces, separate position/normal indices, points and lines ignored.
/// Set field by field: tobj's optional features (if any crate enables them) add fields.
#[allow(clippy::field_reassign_with_default)]
fn load_options() -> tobj::LoadOptions {
    let mut options = tobj::LoadOptions::default();
    options.triangulate = true;
    options.single_index = false;
    options.ignore_points = true;
    options.ignore_lines = true;
    options
}

/// Check every index of every `f`, `l` and `p` statement before tobj sees the file:
/// tobj multiplies unchecked indices (`vn * 3`), which overflows and panics on a
/// huge or too-negative index. OBJ indices are 1-based; negative ones count back from
/// the last element of that kind read so far.
fn check_indices(bytes: &[u8]) -> Result<(), ScanError> {
    let text = String::from_utf8_lossy(bytes);
    let kinds = ["v", "vt", "vn"];
    let mut total = [0i64; 3];
    for line in text.lines() {
        if let Some(k) = line
            .split_whitespace()
            .next()
            .and_then(|w| kinds.iter().position(|&n| n == w))
        {
            total[k] += 1;
        }
    }
    let mut seen = [0i64; 3];
    let mut face = 0u64;
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let Some(word) = words.next() else { continue };
        if let Some(k) = kinds.iter().position(|&n| n == word) {
            seen[k] += 1;
            continue;
        }
        if !matches!(word, "f" | "l" | "p") {
            continue;
        }
        for corner in words {
            for (k, part) in corner.split('/').take(3).enumerate() {
                if part.is_empty() {
                    continue;
                }
                // Not a number: tobj reports the syntax error itself.
                let Ok(index) = part.parse::<i64>() else {
                    continue;
                };
                let resolved = if index < 0 {
                    seen[k] + index + 1
                } else {
                    index
                };
                if resolved >= 1 && resolved <= total[k] {
                    continue;
                }
                return Err(if k == 0 && word == "f" {
                    ScanError::IndexOutOfRange {
                        format: F,
                        face,
                        index,
                        vertices: total[0] as u64,
                    }
                } else {
                    let what = ["vertex", "texture coordinate", "normal"][k];
                    ScanError::malformed(
                        F,
                        format!(
                            "line {}: '{word}' refers to {what} {index}, but the file has {} of them",
                            line_no + 1,
                            total[k]
                        ),
                    )
                });
            }
        }
        if word == "f" {
            face += 1;
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_indices_are_located_before_tobj_sees_them() {
        let e = check_indices(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
        assert!(
            matches!(
                e,
                Err(ScanError::IndexOutOfRange {
                    face: 0,
                    index: 9,
                    vertices: 3,
                    ..
                })
            ),
            "{e:?}"
        );
        let e = check_indices(b"v 0 0 0\nf 1 -2 1\n");
        assert!(
            matches!(
                e,
                Err(ScanError::IndexOutOfRange {
                    face: 0,
                    index: -2,
                    ..
                })
            ),
            "{e:?}"
        );
        // The fuzzer's find: a normal index that made tobj overflow.
        let e = check_indices(b"v 0 0 0\nvn 0 0 1\nf 1//1 1//-4 1//1\n").unwrap_err();
        assert!(e.to_string().contains("refers to normal -4"), "{e}");
        let e = check_indices(b"v 0 0 0\nf 1/4611686018427387904 1 1\n").unwrap_err();
        assert!(e.to_string().contains("texture coordinate"), "{e}");
        assert!(check_indices(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nf 1 2 3\n").is_ok());
    }
}
