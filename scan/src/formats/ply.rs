//! PLY: ascii, binary little endian and binary big endian; the `vertex` element's x, y,
//! z with optional normals (nx ny nz) and colours (red green blue), and the `face`
//! element's index lists (polygons are fan-triangulated). Other elements and properties
//! are skipped. Written by hand rather than with `ply-rs`: that crate panics on header
//! counts that overflow (`parse().unwrap()`), stores every element as a string-keyed
//! hash map (too slow for 1 M-point uploads) and cannot check counts against the file
//! size before allocating.

use std::io::Write;

use nalgebra::{Point3, Vector3};

use crate::read::{Budget, RawScan};
use crate::{Encoding, Format, Limits, Scan, ScanError};

const F: Format = Format::Ply;
/// A header longer than this is not a PLY header.
const MAX_HEADER: usize = 1 << 20;

pub(crate) fn has_magic(bytes: &[u8]) -> bool {
    bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// Decode one value from exactly `self.size()` bytes.
    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Self::I8 => b[0] as i8 as f64,
            Self::U8 => b[0] as f64,
            Self::I16 => num!(i16, 2),
            Self::U16 => num!(u16, 2),
            Self::I32 => num!(i32, 4),
            Self::U32 => num!(u32, 4),
            Self::F32 => num!(f32, 4),
            Self::F64 => num!(f64, 8),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

impl Element {
    /// Row size in bytes when every property is a scalar.
    fn fixed_stride(&self) -> Option<usize> {
        self.props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => Some(s.size()),
                Kind::List { .. } => None,
            })
            .sum()
    }

    fn find(&self, names: &[&str]) -> Option<usize> {
        self.props
            .iter()
            .position(|p| names.contains(&p.name.as_str()))
    }

    /// Plural noun for messages: "vertices", "faces", "edges".
    fn noun(&self) -> String {
        match self.name.as_str() {
            "vertex" => "vertices".into(),
            name => format!("{name}s"),
        }
    }
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, ScanError> {
    if !has_magic(bytes) {
        return Err(ScanError::malformed(
            F,
            "the file does not start with the line 'ply'",
        ));
    }
    let (end, body) = end_of_header(bytes)?;
    let text = std::str::from_utf8(&bytes[..end])
        .map_err(|_| ScanError::malformed(F, "the header is not ascii text"))?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (no, line) in text.lines().enumerate().skip(1) {
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        let bad = |what: &str| {
            ScanError::malformed(
                F,
                format!("header line {}: {what}: '{}'", no + 1, line.trim()),
            )
        };
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", enc, _version] => {
                encoding = Some(match *enc {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLittleEndian,
                    "binary_big_endian" => Encoding::BinaryBigEndian,
                    _ => {
                        return Err(bad(
                            "unknown format (ascii, binary_little_endian, binary_big_endian)",
                        ));
                    }
                })
            }
            ["element", name, count] => {
                let count = count
                    .parse::<u64>()
                    .map_err(|_| bad("the element count is not a non-negative integer"))?;
                // Which one would hold the geometry is ambiguous.
                if matches!(*name, "vertex" | "face") && elements.iter().any(|e| e.name == *name) {
                    return Err(bad("a second element of this name"));
                }
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            ["property", "list", count, item, name] => {
                let kind = Kind::List {
                    count: Scalar::parse(count).ok_or_else(|| bad("unknown list count type"))?,
                    item: Scalar::parse(item).ok_or_else(|| bad("unknown list item type"))?,
                };
                if matches!(
                    kind,
                    Kind::List {
                        count: Scalar::F32 | Scalar::F64,
                        ..
                    }
                ) {
                    return Err(bad("a list count must be an integer type"));
                }
                let element = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before any element"))?;
                element.props.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            ["property", ty, name] => {
                let kind =
                    Kind::Scalar(Scalar::parse(ty).ok_or_else(|| bad("unknown property type"))?);
                let element = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before any element"))?;
                element.props.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            _ => return Err(bad("not a PLY header line")),
        }
    }
    let encoding =
        encoding.ok_or_else(|| ScanError::malformed(F, "the header has no 'format' line"))?;
    Ok(Header {
        encoding,
        elements,
        body,
    })
}

/// (start of the `end_header` line, start of the body).
fn end_of_header(bytes: &[u8]) -> Result<(usize, usize), ScanError> {
    let mut start = 0;
    while start < bytes.len().min(MAX_HEADER) {
        let len = bytes[start..].iter().position(|&b| b == b'\n');
        let line = &bytes[start..start + len.unwrap_or(bytes.len() - start)];
        if line.trim_ascii() == b"end_header" {
            return Ok((start, len.map_or(bytes.len(), |l| start + l + 1)));
        }
        match len {
            Some(l) => start += l + 1,
            None => break,
        }
    }
    if bytes.len() < MAX_HEADER {
        Err(ScanError::truncated(
            F,
            "the header has no 'end_header' line",
        ))
    } else {
        Err(ScanError::malformed(
            F,
            "no 'end_header' line within the first MiB",
        ))
    }
}

/// Where the vertex data we keep sits among an element's properties.
#[derive(Debug, Clone)]
struct VertexLayout {
    xyz: [usize; 3],
    normal: Option<[usize; 3]>,
    color: Option<[usize; 3]>,
}

impl VertexLayout {
    fn new(v: &Element) -> Result<Self, ScanError> {
        let triple = |a: &[&str], b: &[&str], c: &[&str]| match (v.find(a), v.find(b), v.find(c)) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let xyz = triple(&["x"], &["y"], &["z"]).ok_or_else(|| {
            ScanError::unsupported(F, "the vertex element has no x, y and z properties")
        })?;
        let layout = Self {
            xyz,
            normal: triple(
                &["nx", "normal_x"],
                &["ny", "normal_y"],
                &["nz", "normal_z"],
            ),
            color: triple(
                &["red", "r", "diffuse_red"],
                &["green", "g", "diffuse_green"],
                &["blue", "b", "diffuse_blue"],
            ),
        };
        let used = layout
            .xyz
            .iter()
            .chain(layout.normal.iter().flatten())
            .chain(layout.color.iter().flatten());
        for &i in used {
            if matches!(v.props[i].kind, Kind::List { .. }) {
                return Err(ScanError::unsupported(
                    F,
                    format!(
                        "vertex property '{}' is a list, expected a number",
                        v.props[i].name
                    ),
                ));
            }
        }
        Ok(layout)
    }
}

fn color_byte(value: f64, ty: Scalar) -> u8 {
    match ty {
        Scalar::F32 | Scalar::F64 => (value.clamp(0.0, 1.0) * 255.0).round() as u8,
        Scalar::U16 => (value / 257.0).round().clamp(0.0, 255.0) as u8,
        _ => value.clamp(0.0, 255.0) as u8,
    }
}

/// Collects what we keep while rows are decoded, whatever the encoding. A counting
/// sink only adds up the triangles the face lists will make (the first of two passes,
/// so that nothing is allocated before the totals are checked).
struct Sink<'h> {
    raw: RawScan,
    normals: Vec<Vector3<f32>>,
    colors: Vec<[u8; 3]>,
    layout: Option<VertexLayout>,
    vertex_element: Option<&'h Element>,
    vertex_count: u64,
    max_faces: usize,
    counting: bool,
    /// Triangles of the polygons begun so far.
    triangle_count: u64,
    /// The polygon being read: corners seen, its first and previous vertex.
    corner: u64,
    first: u32,
    prev: u32,
}

impl Sink<'_> {
    fn push_vertex(&mut self, values: &[f64]) {
        if self.counting {
            return;
        }
        let Some(layout) = &self.layout else { return };
        let [x, y, z] = layout.xyz.map(|i| values[i] as f32);
        self.raw.points.push(Point3::new(x, y, z));
        if let Some([a, b, c]) = layout.normal {
            self.normals.push(Vector3::new(
                values[a] as f32,
                values[b] as f32,
                values[c] as f32,
            ));
        }
        if let (Some(idx), Some(v)) = (layout.color, self.vertex_element) {
            self.colors.push(idx.map(|i| match v.props[i].kind {
                Kind::Scalar(s) => color_byte(values[i], s),
                Kind::List { .. } => 0,
            }));
        }
    }

    /// Start a face of `corners` vertices: the triangles it will make are counted
    /// against the limit before any of its indices is read.
    fn begin_polygon(&mut self, corners: u64) -> Result<(), ScanError> {
        let total = self
            .triangle_count
            .saturating_add(corners.saturating_sub(2));
        if total > self.max_faces as u64 {
            return Err(ScanError::TooLarge {
                format: F,
                what: "triangles (after splitting polygons)",
                count: total,
                limit: self.max_faces as u64,
            });
        }
        self.triangle_count = total;
        self.corner = 0;
        Ok(())
    }

    /// One vertex index of the current face, fan-triangulated as it comes.
    fn push_corner(&mut self, face: u64, v: f64) -> Result<(), ScanError> {
        if self.counting {
            return Ok(());
        }
        if !(v.fract() == 0.0 && v >= 0.0 && v < self.vertex_count as f64) {
            return Err(ScanError::IndexOutOfRange {
                format: F,
                face,
                index: if v.is_finite() { v as i64 } else { -1 },
                vertices: self.vertex_count,
            });
        }
        let v = v as u32;
        match self.corner {
            0 => self.first = v,
            1 => {}
            _ => self.raw.triangles.push([self.first, self.prev, v]),
        }
        self.prev = v;
        self.corner += 1;
        Ok(())
    }
}

fn sink<'h>(
    header: &Header,
    vertex: Option<&'h Element>,
    layout: Option<VertexLayout>,
    limits: &Limits,
    reserve: Option<(usize, usize)>,
) -> Sink<'h> {
    let (points, triangles) = reserve.unwrap_or((0, 0));
    let with = |keep: bool| if keep { points } else { 0 };
    Sink {
        raw: RawScan {
            points: Vec::with_capacity(points),
            triangles: Vec::with_capacity(triangles),
            encoding: Some(header.encoding),
            ..RawScan::default()
        },
        normals: Vec::with_capacity(with(layout.as_ref().is_some_and(|l| l.normal.is_some()))),
        colors: Vec::with_capacity(with(layout.as_ref().is_some_and(|l| l.color.is_some()))),
        layout,
        vertex_element: vertex,
        vertex_count: vertex.map_or(0, |v| v.count),
        max_faces: limits.max_faces,
        counting: reserve.is_none(),
        triangle_count: 0,
        corner: 0,
        first: 0,
        prev: 0,
    }
}

fn decode(body: &[u8], header: &Header, sink: &mut Sink) -> Result<(), ScanError> {
    match header.encoding {
        Encoding::Ascii => read_ascii(body, &header.elements, sink),
        enc => read_binary(
            body,
            &header.elements,
            enc == Encoding::BinaryBigEndian,
            sink,
        ),
    }
}

pub(crate) fn read(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    let header = parse_header(bytes)?;
    let vertex = header.elements.iter().find(|e| e.name == "vertex");
    let face = header.elements.iter().find(|e| e.name == "face");
    let vertex_count = vertex.map_or(0, |v| v.count);
    if vertex_count > limits.max_points as u64 {
        return Err(ScanError::TooLarge {
            format: F,
            what: "vertices",
            count: vertex_count,
            limit: limits.max_points as u64,
        });
    }
    if let Some(f) = face
        && f.count > limits.max_faces as u64
    {
        return Err(ScanError::TooLarge {
            format: F,
            what: "faces",
            count: f.count,
            limit: limits.max_faces as u64,
        });
    }
    let body = &bytes[header.body..];
    // Every row takes at least one byte per property in any encoding: a bound on the
    // counts before anything is reserved.
    for e in &header.elements {
        let min_bytes = e.count.saturating_mul(e.props.len() as u64);
        if min_bytes > body.len() as u64 {
            let rows_available = body.len() as u64 / e.props.len().max(1) as u64;
            let rows_available = match (header.encoding, e.fixed_stride()) {
                (Encoding::Ascii, _) | (_, None) => rows_available,
                (_, Some(stride)) => body.len() as u64 / stride.max(1) as u64,
            };
            return Err(ScanError::truncated(
                F,
                format!(
                    "the header says {} {} but the file ends after {rows_available}",
                    e.count,
                    e.noun()
                ),
            ));
        }
    }
    let layout = vertex.map(VertexLayout::new).transpose()?;
    let has_normals = layout.as_ref().is_some_and(|l| l.normal.is_some());
    let has_colors = layout.as_ref().is_some_and(|l| l.color.is_some());
    // A polygon of n corners makes n - 2 triangles from as few as n bytes: count them
    // all (and check the limits) in a first pass that allocates nothing.
    let mut triangles = 0;
    if face.is_some_and(|f| f.count > 0 && index_list(f).is_some()) {
        let mut counter = sink(&header, vertex, layout.clone(), limits, None);
        decode(body, &header, &mut counter)?;
        triangles = counter.triangle_count;
    }
    Budget::new(F, bytes.len(), limits).check_scan(
        vertex_count,
        has_normals,
        has_colors,
        triangles,
        0,
    )?;
    let reserve = (vertex_count as usize, triangles as usize);
    let mut sink = sink(&header, vertex, layout, limits, Some(reserve));
    decode(body, &header, &mut sink)?;
    let mut raw = sink.raw;
    if has_normals {
        raw.normals = Some(sink.normals);
    }
    if has_colors {
        raw.colors = Some(sink.colors);
    }
    Ok(raw)
}

/// The list property holding a face's vertex indices.
fn index_list(face: &Element) -> Option<usize> {
    face.find(&["vertex_indices", "vertex_index"]).or_else(|| {
        face.props
            .iter()
            .position(|p| matches!(p.kind, Kind::List { .. }))
    })
}

fn read_ascii(body: &[u8], elements: &[Element], sink: &mut Sink) -> Result<(), ScanError> {
    let text = std::str::from_utf8(body).map_err(|e| {
        ScanError::malformed(
            F,
            format!(
                "ascii data is not text (bad byte at offset {})",
                e.valid_up_to()
            ),
        )
    })?;
    let mut tokens = text.split_ascii_whitespace();
    let mut values = Vec::new();
    for e in elements {
        let is_vertex = e.name == "vertex";
        let is_face = e.name == "face";
        let indices = if is_face { index_list(e) } else { None };
        if e.props.is_empty() {
            continue;
        }
        // A counting pass parses only list lengths; values are parsed once, when kept.
        let parse_values = !sink.counting;
        for row in 0..e.count {
            values.clear();
            let mut next = |parse: bool| -> Result<f64, ScanError> {
                let tok = tokens.next().ok_or_else(|| {
                    ScanError::truncated(
                        F,
                        format!(
                            "the header says {} {} but the file ends after {row}",
                            e.count,
                            e.noun()
                        ),
                    )
                })?;
                if !parse {
                    return Ok(0.0);
                }
                tok.parse::<f64>().map_err(|_| {
                    ScanError::malformed(F, format!("{} {row}: '{tok}' is not a number", e.name))
                })
            };
            for (pi, p) in e.props.iter().enumerate() {
                match p.kind {
                    Kind::Scalar(_) => values.push(next(parse_values)?),
                    Kind::List { .. } => {
                        let n = next(true)?;
                        if !(n.fract() == 0.0 && n >= 0.0) {
                            return Err(ScanError::malformed(
                                F,
                                format!(
                                    "{} {row}: list length {n} is not a non-negative integer",
                                    e.name
                                ),
                            ));
                        }
                        let is_index = Some(pi) == indices;
                        if is_index {
                            sink.begin_polygon(n as u64)?;
                        }
                        for _ in 0..n as u64 {
                            let v = next(parse_values)?;
                            if is_index {
                                sink.push_corner(row, v)?;
                            }
                        }
                        values.push(0.0);
                    }
                }
            }
            if is_vertex {
                sink.push_vertex(&values);
            }
        }
    }
    Ok(())
}

fn read_binary(
    body: &[u8],
    elements: &[Element],
    big: bool,
    sink: &mut Sink,
) -> Result<(), ScanError> {
    let mut pos = 0usize;
    let mut values = Vec::new();
    for e in elements {
        let is_vertex = e.name == "vertex";
        let is_face = e.name == "face";
        let indices = if is_face { index_list(e) } else { None };
        let truncated = |row: u64| {
            ScanError::truncated(
                F,
                format!(
                    "the header says {} {} but the file ends after {row}",
                    e.count,
                    e.noun()
                ),
            )
        };
        if let Some(stride) = e.fixed_stride() {
            // Fast path: fixed-size rows, bounds checked once for the whole element.
            let total = (e.count as usize)
                .checked_mul(stride)
                .ok_or_else(|| truncated(0))?;
            if body.len() - pos < total {
                return Err(truncated(((body.len() - pos) / stride.max(1)) as u64));
            }
            if is_vertex && !sink.counting {
                let offsets: Vec<(usize, Scalar)> = e
                    .props
                    .iter()
                    .scan(0usize, |off, p| {
                        let Kind::Scalar(s) = p.kind else { return None };
                        let here = *off;
                        *off += s.size();
                        Some((here, s))
                    })
                    .collect();
                values.resize(offsets.len(), 0.0);
                for row in body[pos..pos + total].chunks_exact(stride.max(1)) {
                    for (v, &(off, s)) in values.iter_mut().zip(&offsets) {
                        *v = s.decode(&row[off..off + s.size()], big);
                    }
                    sink.push_vertex(&values);
                }
            }
            pos += total;
            continue;
        }
        for row in 0..e.count {
            values.clear();
            for (pi, p) in e.props.iter().enumerate() {
                match p.kind {
                    Kind::Scalar(s) => {
                        let b = body
                            .get(pos..pos + s.size())
                            .ok_or_else(|| truncated(row))?;
                        values.push(s.decode(b, big));
                        pos += s.size();
                    }
                    Kind::List { count, item } => {
                        let b = body
                            .get(pos..pos + count.size())
                            .ok_or_else(|| truncated(row))?;
                        let n = count.decode(b, big);
                        pos += count.size();
                        if n < 0.0 {
                            return Err(ScanError::malformed(
                                F,
                                format!("{} {row}: negative list length {n}", e.name),
                            ));
                        }
                        let len = (n as usize)
                            .checked_mul(item.size())
                            .ok_or_else(|| truncated(row))?;
                        let items = body
                            .get(pos..pos.saturating_add(len))
                            .ok_or_else(|| truncated(row))?;
                        pos += len;
                        if Some(pi) == indices {
                            sink.begin_polygon(n as u64)?;
                            if !sink.counting {
                                for b in items.chunks_exact(item.size()) {
                                    sink.push_corner(row, item.decode(b, big))?;
                                }
                            }
                        }
                        values.push(0.0);
                    }
                }
            }
            if is_vertex {
                sink.push_vertex(&values);
            }
        }
    }
    Ok(())
}

/// Write PLY with float x y z, optional float nx ny nz and uchar red green blue, and
/// triangles as `uchar`-counted `int` lists.
pub(crate) fn write(scan: &Scan, encoding: Encoding, out: &mut dyn Write) -> std::io::Result<()> {
    let name = match encoding {
        Encoding::Ascii => "ascii",
        Encoding::BinaryBigEndian => "binary_big_endian",
        _ => "binary_little_endian",
    };
    let mut header = format!(
        "ply\nformat {name} 1.0\ncomment written by capgrasp; units: metres\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        scan.points.len()
    );
    if scan.normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if scan.colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if scan.is_mesh() {
        header.push_str(&format!(
            "element face {}\nproperty list uchar int vertex_indices\n",
            scan.triangles.len()
        ));
    }
    header.push_str("end_header\n");
    out.write_all(header.as_bytes())?;
    let big = encoding == Encoding::BinaryBigEndian;
    let f32b = |v: f32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let i32b = |v: u32| {
        if big {
            (v as i32).to_be_bytes()
        } else {
            (v as i32).to_le_bytes()
        }
    };
    if encoding == Encoding::Ascii {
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
        for t in &scan.triangles {
            writeln!(out, "3 {} {} {}", t[0], t[1], t[2])?;
        }
        return Ok(());
    }
    let mut buf = Vec::with_capacity(scan.points.len() * 27 + scan.triangles.len() * 13);
    for (i, p) in scan.points.iter().enumerate() {
        for c in [p.x, p.y, p.z] {
            buf.extend_from_slice(&f32b(c));
        }
        if let Some(ns) = &scan.normals {
            for c in [ns[i].x, ns[i].y, ns[i].z] {
                buf.extend_from_slice(&f32b(c));
            }
        }
        if let Some(cs) = &scan.colors {
            buf.extend_from_slice(&cs[i]);
        }
    }
    for t in &scan.triangles {
        buf.push(3);
        for &v in t {
            buf.extend_from_slice(&i32b(v));
        }
    }
    out.write_all(&buf)
}
