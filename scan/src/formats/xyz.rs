//! XYZ/CSV text clouds: one point per line, `x y z`, optionally normals `nx ny nz` and
//! colours `r g b` (0-255), separated by spaces, tabs, commas or semicolons. A first
//! line of column names (`x,y,z,nx,ny,nz`, also as a `#` comment) says which is which;
//! without one, 6 columns are normals unless they look like 0-255 integers (colours).

use std::io::Write;

use nalgebra::{Point3, Vector3};

use crate::read::{Budget, RawScan};
use crate::{Encoding, Format, Limits, Scan, ScanError};

const F: Format = Format::Xyz;

#[derive(Debug, Clone, Copy, Default)]
struct Columns {
    xyz: [usize; 3],
    normal: Option<[usize; 3]>,
    color: Option<[usize; 3]>,
    count: usize,
}

fn split(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c.is_ascii_whitespace() || c == ',' || c == ';')
        .filter(|t| !t.is_empty())
}

fn is_comment(line: &str) -> bool {
    line.starts_with('#') || line.starts_with("//")
}

/// Column layout from a header of names, if every name is known and x, y, z are there.
fn columns_from_names(names: &[&str]) -> Option<Columns> {
    let find = |wanted: &[&str]| {
        names.iter().position(|n| {
            wanted
                .iter()
                .any(|w| n.trim_matches('"').eq_ignore_ascii_case(w))
        })
    };
    let xyz = [find(&["x"])?, find(&["y"])?, find(&["z"])?];
    let normal = match (
        find(&["nx", "normal_x", "n_x"]),
        find(&["ny", "normal_y", "n_y"]),
        find(&["nz", "normal_z", "n_z"]),
    ) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let color = match (
        find(&["r", "red"]),
        find(&["g", "green"]),
        find(&["b", "blue"]),
    ) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    Some(Columns {
        xyz,
        normal,
        color,
        count: names.len(),
    })
}

fn columns_from_values(values: &[f64]) -> Columns {
    let mut cols = Columns {
        xyz: [0, 1, 2],
        count: values.len(),
        ..Columns::default()
    };
    if values.len() >= 9 {
        cols.normal = Some([3, 4, 5]);
        cols.color = Some([6, 7, 8]);
    } else if values.len() >= 6 {
        let rest = &values[3..6];
        let colourish = rest
            .iter()
            .all(|v| v.fract() == 0.0 && (0.0..=255.0).contains(v))
            && rest.iter().any(|&v| v > 1.0);
        if colourish {
            cols.color = Some([3, 4, 5]);
        } else {
            cols.normal = Some([3, 4, 5]);
        }
    }
    cols
}

/// Text whose first data line is three or more numbers.
pub(crate) fn looks_like(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(4096)];
    let text = match std::str::from_utf8(head) {
        Ok(t) => t,
        Err(e) => match std::str::from_utf8(&head[..e.valid_up_to()]) {
            Ok(t) => t,
            Err(_) => return false,
        },
    };
    let mut lines = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !is_comment(l));
    let first = lines.next();
    let numeric = |l: &str| {
        let tokens: Vec<&str> = split(l).collect();
        tokens.len() >= 3 && tokens.iter().all(|t| t.parse::<f64>().is_ok())
    };
    match first {
        Some(l) if numeric(l) => true,
        // A header of column names, then numbers.
        Some(l) => {
            columns_from_names(&split(l).collect::<Vec<_>>()).is_some()
                && lines.next().is_some_and(numeric)
        }
        None => false,
    }
}

pub(crate) fn read(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        ScanError::malformed(
            F,
            format!(
                "not a text file (byte {} is not UTF-8); XYZ/CSV clouds are text",
                e.valid_up_to()
            ),
        )
    })?;
    let line_count = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
    // A point's line takes at least 6 bytes ("0 0 0" and a line break): a bound on the
    // points that is reserved once, so the vectors never grow.
    let most_points = line_count.min((bytes.len() + 1) / 6).min(limits.max_points);
    let budget = Budget::new(F, bytes.len(), limits);
    budget.check_scan(most_points as u64, false, false, 0, 0)?;
    let mut raw = RawScan {
        points: Vec::with_capacity(most_points),
        encoding: Some(Encoding::Ascii),
        ..RawScan::default()
    };
    let mut normals = Vec::new();
    let mut colors = Vec::new();
    let mut columns: Option<Columns> = None;
    let mut values = Vec::with_capacity(9);
    for (line_no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        if is_comment(line) {
            if columns.is_none() && raw.points.is_empty() {
                let names: Vec<&str> = split(line.trim_start_matches(['#', '/'])).collect();
                columns = columns_from_names(&names);
            }
            continue;
        }
        values.clear();
        let mut bad_token = None;
        for t in split(line) {
            match t.parse::<f64>() {
                Ok(v) => values.push(v),
                Err(_) => {
                    bad_token = Some(t);
                    break;
                }
            }
        }
        if let Some(tok) = bad_token {
            if columns.is_none() && raw.points.is_empty() {
                let names: Vec<&str> = split(line).collect();
                if let Some(c) = columns_from_names(&names) {
                    columns = Some(c);
                    continue;
                }
            }
            return Err(ScanError::malformed(
                F,
                format!("line {}: '{tok}' is not a number", line_no + 1),
            ));
        }
        if raw.points.is_empty() && normals.capacity() == 0 && colors.capacity() == 0 {
            let cols = *columns.get_or_insert_with(|| columns_from_values(&values));
            budget.check_scan(
                most_points as u64,
                cols.normal.is_some(),
                cols.color.is_some(),
                0,
                0,
            )?;
            if cols.normal.is_some() {
                normals.reserve_exact(most_points);
            }
            if cols.color.is_some() {
                colors.reserve_exact(most_points);
            }
        }
        let cols = *columns.get_or_insert_with(|| columns_from_values(&values));
        if values.len() < 3 || values.len() != cols.count {
            return Err(ScanError::malformed(
                F,
                format!(
                    "line {} has {} values, but the file's lines have {} (x y z first)",
                    line_no + 1,
                    values.len(),
                    cols.count.max(3)
                ),
            ));
        }
        if raw.points.len() >= limits.max_points {
            return Err(ScanError::TooLarge {
                format: F,
                what: "points (lines)",
                count: line_count as u64,
                limit: limits.max_points as u64,
            });
        }
        let [x, y, z] = cols.xyz.map(|i| values[i] as f32);
        raw.points.push(Point3::new(x, y, z));
        if let Some([a, b, c]) = cols.normal {
            normals.push(Vector3::new(
                values[a] as f32,
                values[b] as f32,
                values[c] as f32,
            ));
        }
        if let Some(idx) = cols.color {
            colors.push(idx.map(|i| values[i].clamp(0.0, 255.0).round() as u8));
        }
    }
    if columns.is_some_and(|c| c.normal.is_some()) {
        raw.normals = Some(normals);
    }
    if columns.is_some_and(|c| c.color.is_some()) {
        raw.colors = Some(colors);
    }
    Ok(raw)
}

pub(crate) fn write(scan: &Scan, out: &mut dyn Write) -> std::io::Result<()> {
    let mut header = String::from("# x y z");
    if scan.normals.is_some() {
        header.push_str(" nx ny nz");
    }
    if scan.colors.is_some() {
        header.push_str(" r g b");
    }
    writeln!(out, "{header}")?;
    for (i, p) in scan.points.iter().enumerate() {
        write!(out, "{} {} {}", p.x, p.y, p.z)?;
        if let Some(ns) = &scan.normals {
            write!(out, " {} {} {}", ns[i].x, ns[i].y, ns[i].z)?;
        }
        if let Some(cs) = &scan.colors {
            write!(out, " {} {} {}", cs[i][0], cs[i][1], cs[i][2])?;
        }
        writeln!(out)?;
    }
    Ok(())
}
