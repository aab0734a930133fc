//! STL, ascii and binary: read by hand, binary written with `stl_io`. capgrasp decides
//! between ascii and binary itself: many binary exporters start their 80-byte header
//! with "solid". Triangle counts are checked against the file size and the memory
//! budget before anything is allocated, and corners are merged into shared vertices by
//! sorting (`stl_io`'s hash map took about five times the file size).

use std::io::Write;

use nalgebra::Point3;

use crate::read::{Budget, RawScan};
use crate::{Encoding, Format, Limits, Scan, ScanError};

const F: Format = Format::Stl;
const HEADER: usize = 84;
const TRIANGLE: usize = 50;

/// The triangle count of a binary STL whose size matches its header exactly.
fn exact_binary_count(bytes: &[u8]) -> Option<u64> {
    let n = u32::from_le_bytes(bytes.get(80..84)?.try_into().ok()?) as u64;
    (HEADER as u64 + TRIANGLE as u64 * n == bytes.len() as u64).then_some(n)
}

fn starts_with_solid(bytes: &[u8]) -> bool {
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    bytes[start..].starts_with(b"solid")
}

pub(crate) fn looks_like(bytes: &[u8]) -> bool {
    exact_binary_count(bytes).is_some() || starts_with_solid(bytes)
}

pub(crate) fn read(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    let binary = exact_binary_count(bytes).is_some() || !starts_with_solid(bytes);
    if binary {
        read_binary(bytes, limits)
    } else {
        read_ascii(bytes, limits)
    }
}

fn read_binary(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    if bytes.len() < HEADER {
        return Err(ScanError::truncated(
            F,
            format!(
                "a binary STL needs an 84-byte header, but the file has only {} bytes",
                bytes.len()
            ),
        ));
    }
    let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
    if count > limits.max_faces as u64 {
        return Err(ScanError::TooLarge {
            format: F,
            what: "triangles",
            count,
            limit: limits.max_faces as u64,
        });
    }
    let available = (bytes.len() - HEADER) as u64 / TRIANGLE as u64;
    if available < count {
        return Err(ScanError::truncated(
            F,
            format!("the header says {count} triangles but the file ends after {available}"),
        ));
    }
    if count == 0 {
        return Err(ScanError::NoPoints { format: F });
    }
    Budget::new(F, bytes.len(), limits).check(count * MERGE_BYTES_PER_TRIANGLE, || {
        format!("{count} triangles while their vertices are merged")
    })?;
    let data = &bytes[HEADER..HEADER + count as usize * TRIANGLE];
    // Each 50-byte record: normal, three vertices (f32 LE), attribute bytes.
    let corner = |c: usize| {
        let at = (c / 3) * TRIANGLE + 12 + (c % 3) * 12;
        let f = |k: usize| {
            let o = at + 4 * k;
            f32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]])
        };
        [f(0), f(1), f(2)]
    };
    merge(
        count as usize * 3,
        corner,
        Encoding::BinaryLittleEndian,
        limits,
    )
}

/// Bytes per triangle while corners are merged into shared vertices: a sort key per
/// corner (16 bytes) and its vertex index (4 bytes).
const MERGE_BYTES_PER_TRIANGLE: u64 = 3 * (16 + 4);

/// The 21 words of an ascii facet; `None` marks a number.
const FACET: [Option<&str>; 21] = [
    Some("facet"),
    Some("normal"),
    None,
    None,
    None,
    Some("outer"),
    Some("loop"),
    Some("vertex"),
    None,
    None,
    None,
    Some("vertex"),
    None,
    None,
    None,
    Some("vertex"),
    None,
    None,
    None,
    Some("endloop"),
    Some("endfacet"),
];

fn read_ascii(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        ScanError::malformed(
            F,
            format!(
                "an ascii STL is text, but byte {} is not UTF-8",
                e.valid_up_to()
            ),
        )
    })?;
    // Every facet ends with the word "endfacet": a bound before anything is reserved.
    let facets = count_words(bytes, b"endfacet");
    if facets > limits.max_faces as u64 {
        return Err(ScanError::TooLarge {
            format: F,
            what: "triangles",
            count: facets,
            limit: limits.max_faces as u64,
        });
    }
    Budget::new(F, bytes.len(), limits)
        .check(facets.saturating_mul(MERGE_BYTES_PER_TRIANGLE + 36), || {
            format!("{facets} facets while their vertices are merged")
        })?;
    let mut corners: Vec<[f32; 3]> = Vec::with_capacity(facets as usize * 3);
    let mut at = 0;
    let mut facet = [[0f32; 3]; 3];
    let mut coord = 0;
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_ascii_whitespace().peekable();
        // `solid NAME` and `endsolid NAME` lines: the name is free text.
        if let Some(w) = words.peek()
            && (starts_with_ignore_case(w, "solid") || w.eq_ignore_ascii_case("endsolid"))
        {
            if at != 0 {
                return Err(ScanError::malformed(
                    F,
                    format!("line {}: '{w}' inside a facet", line_no + 1),
                ));
            }
            continue;
        }
        for w in words {
            match FACET[at] {
                Some(expected) if w.eq_ignore_ascii_case(expected) => {}
                Some(expected) => {
                    return Err(ScanError::malformed(
                        F,
                        format!("line {}: expected '{expected}', found '{w}'", line_no + 1),
                    ));
                }
                None => {
                    let v = w.parse::<f32>().map_err(|_| {
                        ScanError::malformed(
                            F,
                            format!("line {}: '{w}' is not a number", line_no + 1),
                        )
                    })?;
                    // Words 8.. are the vertices; 2..5 the (ignored) normal.
                    if at >= 8 {
                        facet[coord / 3][coord % 3] = v;
                        coord += 1;
                    }
                }
            }
            if at + 1 == FACET.len() {
                // A whole facet, counted among the "endfacet" words reserved for.
                corners.extend_from_slice(&facet);
                coord = 0;
            }
            at = (at + 1) % FACET.len();
        }
    }
    if at != 0 {
        return Err(ScanError::truncated(
            F,
            format!(
                "the ascii STL ends inside facet {} (after '{}')",
                corners.len() / 3 + 1,
                FACET[at - 1].unwrap_or("a number")
            ),
        ));
    }
    merge(corners.len(), |c| corners[c], Encoding::Ascii, limits)
}

fn starts_with_ignore_case(word: &str, prefix: &str) -> bool {
    word.len() >= prefix.len()
        && word.as_bytes()[..prefix.len()].eq_ignore_ascii_case(prefix.as_bytes())
}

fn count_words(hay: &[u8], needle: &[u8]) -> u64 {
    hay.windows(needle.len())
        .filter(|w| w.eq_ignore_ascii_case(needle))
        .count() as u64
}

/// Turn `n` triangle corners (three per triangle, in order) into shared vertices and
/// indexed triangles. Corners with bit-identical coordinates become one vertex;
/// vertices keep the order of their first corner. Sorting keys instead of hashing
/// keeps the working memory at 20 bytes per corner.
fn merge(
    n: usize,
    corner: impl Fn(usize) -> [f32; 3],
    encoding: Encoding,
    limits: &Limits,
) -> Result<RawScan, ScanError> {
    let mut keys: Vec<([u32; 3], u32)> = (0..n)
        .map(|c| (corner(c).map(f32::to_bits), c as u32))
        .collect();
    keys.sort_unstable();
    // Each corner's representative: the first corner with the same coordinates.
    let mut index = vec![0u32; n];
    let mut distinct = 0usize;
    for group in keys.chunk_by(|a, b| a.0 == b.0) {
        distinct += 1;
        let first = group[0].1;
        for &(_, c) in group {
            index[c as usize] = first;
        }
    }
    drop(keys);
    if distinct > limits.max_points {
        return Err(ScanError::TooLarge {
            format: F,
            what: "distinct vertices",
            count: distinct as u64,
            limit: limits.max_points as u64,
        });
    }
    let mut points = Vec::with_capacity(distinct);
    for c in 0..n {
        let first = index[c] as usize;
        if first == c {
            index[c] = points.len() as u32;
            let [x, y, z] = corner(c);
            points.push(Point3::new(x, y, z));
        } else {
            // `first` < c was numbered already.
            index[c] = index[first];
        }
    }
    Ok(RawScan {
        points,
        normals: None,
        colors: None,
        triangles: index.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
        encoding: Some(encoding),
    })
}

fn triangles(scan: &Scan) -> impl ExactSizeIterator<Item = stl_io::Triangle> + '_ {
    scan.triangles.iter().map(|t| {
        let [a, b, c] = t.map(|i| scan.points[i as usize]);
        let n = (b - a).cross(&(c - a));
        let n = if n.norm() > 0.0 { n.normalize() } else { n };
        stl_io::Triangle {
            normal: stl_io::Normal::new([n.x, n.y, n.z]),
            vertices: [a, b, c].map(|p| stl_io::Vertex::new([p.x, p.y, p.z])),
        }
    })
}

fn require_mesh(scan: &Scan) -> Result<(), ScanError> {
    if scan.is_mesh() {
        Ok(())
    } else {
        Err(ScanError::CannotWrite {
            format: F,
            detail: "STL stores triangles only; this scan is a point cloud (write PLY, PCD or XYZ)"
                .into(),
        })
    }
}

pub(crate) fn write_binary(scan: &Scan, out: &mut dyn Write) -> Result<(), ScanError> {
    require_mesh(scan)?;
    stl_io::write_stl(&mut WriteAdapter(out), triangles(scan))
        .map_err(|source| ScanError::Write { format: F, source })
}

pub(crate) fn write_ascii(scan: &Scan, out: &mut dyn Write) -> Result<(), ScanError> {
    require_mesh(scan)?;
    let io = |source| ScanError::Write { format: F, source };
    writeln!(out, "solid capgrasp").map_err(io)?;
    for t in triangles(scan) {
        let [nx, ny, nz] = [t.normal[0], t.normal[1], t.normal[2]];
        writeln!(out, "facet normal {nx:e} {ny:e} {nz:e}\n  outer loop").map_err(io)?;
        for v in t.vertices {
            writeln!(out, "    vertex {:e} {:e} {:e}", v[0], v[1], v[2]).map_err(io)?;
        }
        writeln!(out, "  endloop\nendfacet").map_err(io)?;
    }
    writeln!(out, "endsolid capgrasp").map_err(io)
}

/// `stl_io::write_stl` is generic over a sized writer.
struct WriteAdapter<'a>(&'a mut dyn Write);

impl Write for WriteAdapter<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}
