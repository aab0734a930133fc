//! STL, ascii and binary, read and written with `stl_io`. capgrasp decides between ascii
//! and binary itself: many binary exporters start their 80-byte header with "solid",
//! which `stl_io` would take for ascii; and the triangle count of a binary file is
//! checked against the file size before `stl_io` sees it.

use std::io::{Read, Seek, SeekFrom, Write};

use nalgebra::Point3;

use crate::read::RawScan;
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
    let mut source = BinaryView::new(&bytes[..HEADER + count as usize * TRIANGLE]);
    let mesh = stl_io::read_stl(&mut source).map_err(|e| ScanError::malformed(F, e.to_string()))?;
    to_raw(mesh, Encoding::BinaryLittleEndian, limits)
}

fn read_ascii(bytes: &[u8], limits: &Limits) -> Result<RawScan, ScanError> {
    // Each ascii facet takes at least ~60 bytes; a cheap bound before parsing.
    let facets = memchr_count(bytes, b"endfacet");
    if facets > limits.max_faces as u64 {
        return Err(ScanError::TooLarge {
            format: F,
            what: "triangles",
            count: facets,
            limit: limits.max_faces as u64,
        });
    }
    // stl_io wants "solid " with a space; tolerate "solid\n" and leading blanks.
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(0);
    let body = &bytes[start..];
    let mesh = if body.starts_with(b"solid ") {
        stl_io::read_stl(&mut std::io::Cursor::new(body))
    } else {
        let mut fixed = b"solid ".to_vec();
        fixed.extend_from_slice(&body[5..]);
        stl_io::read_stl(&mut std::io::Cursor::new(fixed))
    }
    .map_err(|e| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => {
            ScanError::truncated(F, format!("{e} (the ascii STL ends inside a facet)"))
        }
        _ => ScanError::malformed(F, e.to_string()),
    })?;
    to_raw(mesh, Encoding::Ascii, limits)
}

fn memchr_count(hay: &[u8], needle: &[u8]) -> u64 {
    hay.windows(needle.len()).filter(|w| *w == needle).count() as u64
}

fn to_raw(
    mesh: stl_io::IndexedMesh,
    encoding: Encoding,
    limits: &Limits,
) -> Result<RawScan, ScanError> {
    if mesh.vertices.len() > limits.max_points {
        return Err(ScanError::TooLarge {
            format: F,
            what: "distinct vertices",
            count: mesh.vertices.len() as u64,
            limit: limits.max_points as u64,
        });
    }
    Ok(RawScan {
        points: mesh
            .vertices
            .iter()
            .map(|v| Point3::new(v[0], v[1], v[2]))
            .collect(),
        normals: None,
        colors: None,
        triangles: mesh
            .faces
            .iter()
            .map(|f| f.vertices.map(|i| i as u32))
            .collect(),
        encoding: Some(encoding),
    })
}

/// A binary STL as `Read + Seek`, with the header's first bytes blanked so `stl_io`'s
/// "solid" probe cannot mistake it for ascii. The header is free text in binary STL.
struct BinaryView<'a> {
    header: [u8; HEADER],
    bytes: &'a [u8],
    pos: u64,
}

impl<'a> BinaryView<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        let mut header = [0u8; HEADER];
        header.copy_from_slice(&bytes[..HEADER]);
        header[..5].copy_from_slice(b"BINRY");
        Self {
            header,
            bytes,
            pos: 0,
        }
    }
}

impl Read for BinaryView<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let pos = self.pos as usize;
        let src: &[u8] = if pos < HEADER {
            &self.header[pos..]
        } else if pos < self.bytes.len() {
            &self.bytes[pos..]
        } else {
            &[]
        };
        let n = src.len().min(buf.len());
        buf[..n].copy_from_slice(&src[..n]);
        self.pos += n as u64;
        Ok(n)
    }
}

impl Seek for BinaryView<'_> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let len = self.bytes.len() as i128;
        let target = match to {
            SeekFrom::Start(p) => p as i128,
            SeekFrom::End(d) => len + d as i128,
            SeekFrom::Current(d) => self.pos as i128 + d as i128,
        };
        if target < 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "seek before start",
            ));
        }
        self.pos = target as u64;
        Ok(self.pos)
    }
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
