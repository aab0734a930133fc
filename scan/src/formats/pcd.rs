//! PCD (the Point Cloud Library's format), DATA ascii, binary and binary_compressed:
//! x y z, optional normal_x normal_y normal_z and packed rgb/rgba. Other fields
//! (intensity, curvature, histograms) are skipped. Written by hand rather than with
//! `pcd-rs`: it allocates the compressed block size the file declares before checking
//! it (a 4 GB allocation from 8 hostile bytes) and builds a heap record per point.

use std::io::Write;

use nalgebra::{Point3, Vector3};

use crate::formats::lzf;
use crate::read::{Budget, RawScan};
use crate::{Encoding, Format, Limits, Scan, ScanError};

const F: Format = Format::Pcd;
const MAX_HEADER: usize = 64 * 1024;

pub(crate) fn has_magic(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(1024)];
    let text = String::from_utf8_lossy(head);
    text.starts_with("# .PCD")
        || text
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty() && !l.starts_with('#'))
            .is_some_and(|l| l.starts_with("VERSION") || l.starts_with("FIELDS"))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Type {
    F,
    I,
    U,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    ty: Type,
    size: usize,
    count: usize,
    /// Byte offset of the field within a point record.
    offset: usize,
}

impl Field {
    fn bytes(&self) -> usize {
        self.size * self.count
    }

    fn decode(&self, b: &[u8]) -> f64 {
        macro_rules! le {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                <$t>::from_le_bytes(a) as f64
            }};
        }
        match (self.ty, self.size) {
            (Type::F, 4) => le!(f32, 4),
            (Type::F, _) => le!(f64, 8),
            (Type::I, 1) => b[0] as i8 as f64,
            (Type::I, 2) => le!(i16, 2),
            (Type::I, 4) => le!(i32, 4),
            (Type::I, _) => le!(i64, 8),
            (Type::U, 1) => b[0] as f64,
            (Type::U, 2) => le!(u16, 2),
            (Type::U, 4) => le!(u32, 4),
            (Type::U, _) => le!(u64, 8),
        }
    }
}

struct Header {
    fields: Vec<Field>,
    points: u64,
    point_size: usize,
    data: Encoding,
    body: usize,
}

/// Indices (into `fields`) of what we keep.
struct Layout {
    xyz: [usize; 3],
    normal: Option<[usize; 3]>,
    rgb: Option<usize>,
}

fn parse_header(bytes: &[u8], limits: &Limits) -> Result<Header, ScanError> {
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<String>> = None;
    let mut types: Option<Vec<String>> = None;
    let mut counts: Option<Vec<String>> = None;
    let (mut width, mut height, mut points) = (None, None, None);
    let mut pos = 0usize;
    let mut line_no = 0;
    loop {
        if pos >= bytes.len().min(MAX_HEADER) {
            return Err(if bytes.len() < MAX_HEADER {
                ScanError::truncated(F, "the header has no DATA line")
            } else {
                ScanError::malformed(F, "no DATA line within the first 64 KiB")
            });
        }
        let len = bytes[pos..].iter().position(|&b| b == b'\n');
        let end = len.map_or(bytes.len(), |l| pos + l);
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| {
                ScanError::malformed(F, format!("header line {} is not text", line_no + 1))
            })?
            .trim();
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut words = line.split_ascii_whitespace();
        let key = words.next().unwrap_or("").to_ascii_uppercase();
        let rest: Vec<String> = words.map(str::to_owned).collect();
        let number = |what: &str| -> Result<u64, ScanError> {
            rest.first()
                .and_then(|w| w.parse::<u64>().ok())
                .ok_or_else(|| {
                    ScanError::malformed(
                        F,
                        format!(
                            "header line {line_no}: {what} needs a non-negative integer: '{line}'"
                        ),
                    )
                })
        };
        match key.as_str() {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" | "COLUMNS" => names = Some(rest),
            "SIZE" => sizes = Some(rest),
            "TYPE" => types = Some(rest),
            "COUNT" => counts = Some(rest),
            "WIDTH" => width = Some(number("WIDTH")?),
            "HEIGHT" => height = Some(number("HEIGHT")?),
            "POINTS" => points = Some(number("POINTS")?),
            "DATA" => {
                let data = match rest.first().map(|s| s.to_ascii_lowercase()).as_deref() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary") => Encoding::BinaryLittleEndian,
                    Some("binary_compressed") => Encoding::BinaryCompressed,
                    _ => {
                        return Err(ScanError::unsupported(
                            F,
                            format!("DATA must be ascii, binary or binary_compressed: '{line}'"),
                        ));
                    }
                };
                let fields = build_fields(names, sizes, types, counts)?;
                let point_size = fields.iter().map(Field::bytes).sum();
                let points = match (points, width, height) {
                    (Some(p), Some(w), h) => {
                        let h = h.unwrap_or(1);
                        if w.checked_mul(h) != Some(p) {
                            return Err(ScanError::mismatch(
                                F,
                                format!("POINTS says {p} but WIDTH x HEIGHT is {w} x {h}"),
                            ));
                        }
                        p
                    }
                    (Some(p), None, _) => p,
                    (None, Some(w), h) => w.saturating_mul(h.unwrap_or(1)),
                    (None, None, _) => {
                        return Err(ScanError::malformed(
                            F,
                            "the header gives neither POINTS nor WIDTH",
                        ));
                    }
                };
                if points > limits.max_points as u64 {
                    return Err(ScanError::TooLarge {
                        format: F,
                        what: "points",
                        count: points,
                        limit: limits.max_points as u64,
                    });
                }
                return Ok(Header {
                    fields,
                    points,
                    point_size,
                    data,
                    body: pos,
                });
            }
            other => {
                return Err(ScanError::malformed(
                    F,
                    format!("header line {line_no}: unknown keyword '{other}'"),
                ));
            }
        }
    }
}

fn build_fields(
    names: Option<Vec<String>>,
    sizes: Option<Vec<String>>,
    types: Option<Vec<String>>,
    counts: Option<Vec<String>>,
) -> Result<Vec<Field>, ScanError> {
    let names = names.ok_or_else(|| ScanError::malformed(F, "the header has no FIELDS line"))?;
    let sizes = sizes.ok_or_else(|| ScanError::malformed(F, "the header has no SIZE line"))?;
    let types = types.ok_or_else(|| ScanError::malformed(F, "the header has no TYPE line"))?;
    let counts = counts.unwrap_or_else(|| vec!["1".into(); names.len()]);
    if sizes.len() != names.len() || types.len() != names.len() || counts.len() != names.len() {
        return Err(ScanError::mismatch(
            F,
            format!(
                "{} FIELDS but {} SIZE, {} TYPE and {} COUNT entries",
                names.len(),
                sizes.len(),
                types.len(),
                counts.len()
            ),
        ));
    }
    let mut offset = 0;
    let mut fields = Vec::with_capacity(names.len());
    for (((name, size), ty), count) in names.into_iter().zip(sizes).zip(types).zip(counts) {
        let ty = match ty.as_str() {
            "F" => Type::F,
            "I" => Type::I,
            "U" => Type::U,
            _ => {
                return Err(ScanError::unsupported(
                    F,
                    format!("field '{name}' has unknown TYPE '{ty}' (F, I or U)"),
                ));
            }
        };
        let size: usize = size.parse().unwrap_or(0);
        let valid = match ty {
            Type::F => matches!(size, 4 | 8),
            _ => matches!(size, 1 | 2 | 4 | 8),
        };
        if !valid {
            return Err(ScanError::unsupported(
                F,
                format!("field '{name}' has an invalid SIZE for its TYPE"),
            ));
        }
        let count: usize = count
            .parse()
            .ok()
            .filter(|&c| (1..=100_000).contains(&c))
            .ok_or_else(|| {
                ScanError::malformed(F, format!("field '{name}' has an invalid COUNT '{count}'"))
            })?;
        fields.push(Field {
            name,
            ty,
            size,
            count,
            offset,
        });
        offset += size * count;
    }
    Ok(fields)
}

fn layout(fields: &[Field]) -> Result<Layout, ScanError> {
    let find = |n: &str| fields.iter().position(|f| f.name == n && f.count == 1);
    let xyz = match (find("x"), find("y"), find("z")) {
        (Some(a), Some(b), Some(c)) => [a, b, c],
        _ => {
            return Err(ScanError::unsupported(
                F,
                "the cloud has no x, y and z fields",
            ));
        }
    };
    let normal = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let rgb = find("rgb")
        .or_else(|| find("rgba"))
        .filter(|&i| fields[i].size == 4);
    Ok(Layout { xyz, normal, rgb })
}

/// PCL packs colour as the bits 0x00RRGGBB of a 4-byte field (often typed F).
fn unpack_rgb(bits: u32) -> [u8; 3] {
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

pub(crate) fn read(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    let header = parse_header(bytes, limits)?;
    let layout = layout(&header.fields)?;
    let body = &bytes[header.body..];
    let n = header.points as usize;
    let truncated = |have: u64| {
        ScanError::truncated(
            F,
            format!(
                "the header says {} points but the file ends after {have}",
                header.points
            ),
        )
    };
    let mut raw = RawScan {
        encoding: Some(header.data),
        ..RawScan::default()
    };
    let budget = Budget::new(F, bytes.len(), limits);
    let (has_normals, has_colors) = (layout.normal.is_some(), layout.rgb.is_some());
    let check_budget =
        |scratch: u64| budget.check_scan(header.points, has_normals, has_colors, 0, scratch);
    match header.data {
        Encoding::Ascii => {
            // Each ascii point needs at least 2 bytes per field value.
            let values_per_point: usize = header.fields.iter().map(|f| f.count).sum();
            if header.points.saturating_mul(values_per_point as u64) > body.len() as u64 {
                let lines = body
                    .split(|&b| b == b'\n')
                    .filter(|l| !l.trim_ascii().is_empty())
                    .count();
                return Err(truncated(lines as u64));
            }
            check_budget(0)?;
            read_ascii(body, &header, &layout, &mut raw)?;
        }
        Encoding::BinaryLittleEndian => {
            let total = n
                .checked_mul(header.point_size)
                .ok_or_else(|| truncated(0))?;
            if body.len() < total {
                return Err(truncated((body.len() / header.point_size.max(1)) as u64));
            }
            check_budget(0)?;
            decode_rows(&body[..total], n, &header, &layout, &mut raw, |f, i| {
                i * header.point_size + f.offset
            });
        }
        _ => {
            let sizes = body.get(..8).ok_or_else(|| {
                ScanError::truncated(F, "binary_compressed data needs an 8-byte size prefix")
            })?;
            let packed_len = u32::from_le_bytes([sizes[0], sizes[1], sizes[2], sizes[3]]) as u64;
            let unpacked_len = u32::from_le_bytes([sizes[4], sizes[5], sizes[6], sizes[7]]) as u64;
            let expected = header.points * header.point_size as u64;
            if unpacked_len != expected {
                return Err(ScanError::mismatch(
                    F,
                    format!(
                        "the compressed block unpacks to {unpacked_len} bytes, but {} points of {} bytes need {expected}",
                        header.points, header.point_size
                    ),
                ));
            }
            // The block is unpacked whole (it is column-major) next to the decoded
            // points: both count against the memory this file may use, so a small file
            // cannot expand into gigabytes.
            check_budget(unpacked_len)?;
            let packed = body.get(8..8 + packed_len as usize).ok_or_else(|| {
                ScanError::truncated(
                    F,
                    format!("the compressed block is {packed_len} bytes but the file has only {} after the header", body.len() - 8),
                )
            })?;
            let data = lzf::decompress(packed, unpacked_len as usize)
                .ok_or_else(|| ScanError::malformed(F, "the compressed (LZF) data is corrupt"))?;
            // Column-major: every point's first field, then every point's second, ...
            decode_rows(&data, n, &header, &layout, &mut raw, |f, i| {
                n * f.offset + i * f.bytes()
            });
        }
    }
    Ok(raw)
}

/// Decode `n` points from `data`, where `at(field, i)` is the byte offset of point i's
/// value of `field` (row-major or column-major). `data` holds all of them.
fn decode_rows(
    data: &[u8],
    n: usize,
    header: &Header,
    layout: &Layout,
    raw: &mut RawScan,
    at: impl Fn(&Field, usize) -> usize,
) {
    let fs = &header.fields;
    let value = |k: usize, i: usize| {
        let f = &fs[k];
        let o = at(f, i);
        f.decode(&data[o..o + f.size])
    };
    raw.points = (0..n)
        .map(|i| {
            let [x, y, z] = layout.xyz.map(|k| value(k, i) as f32);
            Point3::new(x, y, z)
        })
        .collect();
    if let Some(ks) = layout.normal {
        raw.normals = Some(
            (0..n)
                .map(|i| Vector3::from(ks.map(|k| value(k, i) as f32)))
                .collect(),
        );
    }
    if let Some(k) = layout.rgb {
        let f = &fs[k];
        raw.colors = Some(
            (0..n)
                .map(|i| {
                    let o = at(f, i);
                    unpack_rgb(u32::from_le_bytes([
                        data[o],
                        data[o + 1],
                        data[o + 2],
                        data[o + 3],
                    ]))
                })
                .collect(),
        );
    }
}

fn read_ascii(
    body: &[u8],
    header: &Header,
    layout: &Layout,
    raw: &mut RawScan,
) -> Result<(), ScanError> {
    let text = std::str::from_utf8(body).map_err(|e| {
        ScanError::malformed(
            F,
            format!(
                "ascii data is not text (bad byte at offset {})",
                e.valid_up_to()
            ),
        )
    })?;
    // Start of each field's values within a line's token list.
    let starts: Vec<usize> = header
        .fields
        .iter()
        .scan(0, |s, f| {
            let here = *s;
            *s += f.count;
            Some(here)
        })
        .collect();
    let per_line: usize = header.fields.iter().map(|f| f.count).sum();
    let n = header.points as usize;
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(if layout.normal.is_some() { n } else { 0 });
    let mut colors = Vec::with_capacity(if layout.rgb.is_some() { n } else { 0 });
    let mut tokens: Vec<&str> = Vec::with_capacity(per_line);
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    for i in 0..n {
        let line = lines.next().ok_or_else(|| {
            ScanError::truncated(
                F,
                format!(
                    "the header says {} points but the file ends after {i}",
                    header.points
                ),
            )
        })?;
        tokens.clear();
        tokens.extend(line.split_ascii_whitespace());
        if tokens.len() != per_line {
            return Err(ScanError::malformed(
                F,
                format!(
                    "point {i} has {} values, but the FIELDS and COUNT lines need {per_line}",
                    tokens.len()
                ),
            ));
        }
        let num = |k: usize| -> Result<f64, ScanError> {
            let t = tokens[starts[k]];
            t.parse::<f64>()
                .map_err(|_| ScanError::malformed(F, format!("point {i}: '{t}' is not a number")))
        };
        let [x, y, z] = [
            num(layout.xyz[0])?,
            num(layout.xyz[1])?,
            num(layout.xyz[2])?,
        ];
        points.push(Point3::new(x as f32, y as f32, z as f32));
        if let Some([a, b, c]) = layout.normal {
            normals.push(Vector3::new(num(a)? as f32, num(b)? as f32, num(c)? as f32));
        }
        if let Some(k) = layout.rgb {
            let v = num(k)?;
            let bits = match header.fields[k].ty {
                Type::F => (v as f32).to_bits(),
                _ => v as u32,
            };
            colors.push(unpack_rgb(bits));
        }
    }
    raw.points = points;
    if layout.normal.is_some() {
        raw.normals = Some(normals);
    }
    if layout.rgb.is_some() {
        raw.colors = Some(colors);
    }
    Ok(())
}

/// Write PCD v0.7 with F4 x y z, optional F4 normal_x.. and a U4 packed rgb.
pub(crate) fn write(scan: &Scan, data: Encoding, out: &mut dyn Write) -> std::io::Result<()> {
    let mut fields = vec!["x", "y", "z"];
    if scan.normals.is_some() {
        fields.extend(["normal_x", "normal_y", "normal_z"]);
    }
    let mut types: Vec<&str> = vec!["F"; fields.len()];
    if scan.colors.is_some() {
        fields.push("rgb");
        types.push("U");
    }
    let n = scan.points.len();
    let data_name = match data {
        Encoding::Ascii => "ascii",
        Encoding::BinaryCompressed => "binary_compressed",
        _ => "binary",
    };
    write!(
        out,
        "# .PCD v0.7 - Point Cloud Data file format (written by capgrasp; units: metres)\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data_name}\n",
        fields.join(" "),
        vec!["4"; fields.len()].join(" "),
        types.join(" "),
        vec!["1"; fields.len()].join(" "),
    )?;
    let packed = |c: [u8; 3]| (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32;
    // Values of field k for point i, as 4 little-endian bytes.
    let cell = |k: usize, i: usize| -> [u8; 4] {
        let p = scan.points[i];
        match (k, &scan.normals) {
            (0..=2, _) => p[k].to_le_bytes(),
            (3..=5, Some(ns)) => ns[i][k - 3].to_le_bytes(),
            _ => packed(scan.colors.as_ref().map_or([0; 3], |cs| cs[i])).to_le_bytes(),
        }
    };
    match data {
        Encoding::Ascii => {
            for i in 0..n {
                let p = scan.points[i];
                write!(out, "{} {} {}", p.x, p.y, p.z)?;
                if let Some(ns) = &scan.normals {
                    write!(out, " {} {} {}", ns[i].x, ns[i].y, ns[i].z)?;
                }
                if let Some(cs) = &scan.colors {
                    write!(out, " {}", packed(cs[i]))?;
                }
                writeln!(out)?;
            }
            Ok(())
        }
        Encoding::BinaryCompressed => {
            let mut columns = Vec::with_capacity(n * 4 * fields.len());
            for k in 0..fields.len() {
                for i in 0..n {
                    columns.extend_from_slice(&cell(k, i));
                }
            }
            let packed_data = lzf::compress(&columns);
            out.write_all(&(packed_data.len() as u32).to_le_bytes())?;
            out.write_all(&(columns.len() as u32).to_le_bytes())?;
            out.write_all(&packed_data)
        }
        _ => {
            let mut rows = Vec::with_capacity(n * 4 * fields.len());
            for i in 0..n {
                for k in 0..fields.len() {
                    rows.extend_from_slice(&cell(k, i));
                }
            }
            out.write_all(&rows)
        }
    }
}
