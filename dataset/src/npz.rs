//! NumPy `.npy` arrays in an uncompressed `.npz` (zip) archive: what `numpy.load` reads.
//!
//! Only little-endian, C-order arrays of the element types the dataset uses are
//! written and read (`<f4`, `<f8`, `|u1`, `<u4`, `<i8`).

use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};

#[derive(Debug, thiserror::Error)]
pub enum NpzError {
    #[error("i/o error: {0}")]
    Io(#[from] std::io::Error),
    #[error("not a readable .npz archive: {0}")]
    Zip(String),
    #[error("array {name}: {reason}")]
    Array { name: String, reason: String },
    #[error("the archive has no array named {0}")]
    Missing(String),
}

impl From<zip::result::ZipError> for NpzError {
    fn from(e: zip::result::ZipError) -> Self {
        NpzError::Zip(e.to_string())
    }
}

/// The element data of an array.
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
    U32(Vec<u32>),
    I64(Vec<i64>),
}

impl Data {
    fn len(&self) -> usize {
        match self {
            Data::F32(v) => v.len(),
            Data::F64(v) => v.len(),
            Data::U8(v) => v.len(),
            Data::U32(v) => v.len(),
            Data::I64(v) => v.len(),
        }
    }

    fn descr(&self) -> &'static str {
        match self {
            Data::F32(_) => "<f4",
            Data::F64(_) => "<f8",
            Data::U8(_) => "|u1",
            Data::U32(_) => "<u4",
            Data::I64(_) => "<i8",
        }
    }

    fn bytes(&self) -> Vec<u8> {
        match self {
            Data::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Data::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Data::U8(v) => v.clone(),
            Data::U32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Data::I64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        }
    }

    fn from_bytes(descr: &str, b: &[u8]) -> Option<Self> {
        fn chunks<const N: usize, T>(b: &[u8], f: fn([u8; N]) -> T) -> Option<Vec<T>> {
            b.len().is_multiple_of(N).then(|| {
                b.chunks_exact(N)
                    .map(|c| f(c.try_into().expect("exact chunk")))
                    .collect()
            })
        }
        Some(match descr {
            "<f4" => Data::F32(chunks(b, f32::from_le_bytes)?),
            "<f8" => Data::F64(chunks(b, f64::from_le_bytes)?),
            "|u1" | "<u1" => Data::U8(b.to_vec()),
            "<u4" => Data::U32(chunks(b, u32::from_le_bytes)?),
            "<i8" => Data::I64(chunks(b, i64::from_le_bytes)?),
            _ => return None,
        })
    }
}

/// An n-dimensional array: shape and row-major data.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: Data,
}

impl Array {
    pub fn new(shape: Vec<usize>, data: Data) -> Self {
        debug_assert_eq!(
            shape.iter().product::<usize>(),
            data.len(),
            "shape matches data"
        );
        Self { shape, data }
    }

    /// `.npy` bytes (format version 1.0).
    pub fn to_npy(&self) -> Vec<u8> {
        let shape = match self.shape.len() {
            0 => "()".to_string(),
            1 => format!("({},)", self.shape[0]),
            _ => format!(
                "({})",
                self.shape
                    .iter()
                    .map(|d| d.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let mut header = format!(
            "{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}",
            self.data.descr()
        );
        // Magic (6) + version (2) + length (2) + header, padded to 64 bytes, ending in \n.
        let total = 10 + header.len() + 1;
        header.push_str(&" ".repeat((64 - total % 64) % 64));
        header.push('\n');
        let mut out = Vec::with_capacity(10 + header.len() + self.data.len() * 8);
        out.extend_from_slice(b"\x93NUMPY\x01\x00");
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(&self.data.bytes());
        out
    }

    pub fn from_npy(name: &str, b: &[u8]) -> Result<Self, NpzError> {
        let bad = |reason: &str| NpzError::Array {
            name: name.to_string(),
            reason: reason.to_string(),
        };
        if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
            return Err(bad("not an .npy array"));
        }
        let (hlen, start) = match b[6] {
            1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10),
            2 | 3 if b.len() >= 12 => (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12),
            _ => return Err(bad("unsupported .npy version")),
        };
        let header = b
            .get(start..start + hlen)
            .ok_or_else(|| bad("truncated header"))?;
        let header = std::str::from_utf8(header).map_err(|_| bad("header is not text"))?;
        let field = |key: &str| -> Option<&str> {
            let i = header.find(&format!("'{key}'"))? + key.len() + 2;
            let rest = header[i..].trim_start().strip_prefix(':')?.trim_start();
            Some(rest)
        };
        let descr = field("descr")
            .and_then(|r| r.strip_prefix('\''))
            .and_then(|r| r.split('\'').next());
        let descr = descr.ok_or_else(|| bad("no descr in header"))?;
        if field("fortran_order").is_some_and(|r| r.starts_with("True")) {
            return Err(bad("Fortran-order arrays are not supported"));
        }
        let shape_txt = field("shape")
            .and_then(|r| r.strip_prefix('('))
            .and_then(|r| r.split(')').next());
        let shape_txt = shape_txt.ok_or_else(|| bad("no shape in header"))?;
        let shape = shape_txt
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<usize>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| bad("bad shape"))?;
        let data = Data::from_bytes(descr, &b[start + hlen..])
            .ok_or_else(|| bad(&format!("unsupported or truncated element type {descr}")))?;
        if shape.iter().product::<usize>() != data.len() {
            return Err(bad("data length does not match the shape"));
        }
        Ok(Self { shape, data })
    }
}

/// Named arrays, written in name order (so the same content gives the same bytes).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Npz {
    pub arrays: BTreeMap<String, Array>,
}

impl Npz {
    pub fn insert(&mut self, name: &str, shape: Vec<usize>, data: Data) {
        self.arrays
            .insert(name.to_string(), Array::new(shape, data));
    }

    pub fn get(&self, name: &str) -> Result<&Array, NpzError> {
        self.arrays
            .get(name)
            .ok_or_else(|| NpzError::Missing(name.to_string()))
    }

    pub fn write_to<W: Write + Seek>(&self, w: W) -> Result<W, NpzError> {
        let mut z = zip::ZipWriter::new(w);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .large_file(true);
        for (name, a) in &self.arrays {
            z.start_file(format!("{name}.npy"), opts)?;
            z.write_all(&a.to_npy())?;
        }
        Ok(z.finish()?)
    }

    pub fn read_from<R: Read + Seek>(r: R) -> Result<Self, NpzError> {
        let mut z = zip::ZipArchive::new(r)?;
        let mut arrays = BTreeMap::new();
        for i in 0..z.len() {
            let mut f = z.by_index(i)?;
            let full = f.name()?.to_string();
            let Some(name) = full.strip_suffix(".npy").map(str::to_string) else {
                continue;
            };
            let mut bytes = Vec::with_capacity(f.size() as usize);
            f.read_to_end(&mut bytes)?;
            arrays.insert(name.clone(), Array::from_npy(&name, &bytes)?);
        }
        Ok(Self { arrays })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npz_round_trip() {
        let mut n = Npz::default();
        n.insert(
            "a",
            vec![2, 3],
            Data::F32(vec![1.0, -2.5, 3.0, f32::MIN_POSITIVE, 5.0, 6.0]),
        );
        n.insert("b", vec![4], Data::U8(vec![0, 1, 2, 255]));
        n.insert("c", vec![1, 1], Data::F64(vec![std::f64::consts::PI]));
        n.insert("d", vec![0, 3], Data::U32(vec![]));
        n.insert("e", vec![], Data::I64(vec![-7]));
        let buf = n
            .write_to(std::io::Cursor::new(Vec::new()))
            .unwrap()
            .into_inner();
        let back = Npz::read_from(std::io::Cursor::new(buf)).unwrap();
        assert_eq!(back, n);
    }

    #[test]
    fn header_is_aligned_and_readable() {
        let a = Array::new(vec![3], Data::F64(vec![1.0, 2.0, 3.0]));
        let b = a.to_npy();
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        assert_eq!(b[10 + hlen - 1], b'\n');
        assert!(
            std::str::from_utf8(&b[10..10 + hlen])
                .unwrap()
                .contains("'shape': (3,)")
        );
        assert!(Array::from_npy("x", &b[..20]).is_err());
        assert!(Npz::read_from(std::io::Cursor::new(b"not a zip".to_vec())).is_err());
    }
}
