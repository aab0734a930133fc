//! Entry points for reading: format detection and the checks every format shares
//! (limits, finite coordinates, index ranges, scaling).

use std::path::Path;

use nalgebra::{Point3, Vector3};

use crate::formats::{obj, pcd, ply, stl, xyz};
use crate::{Encoding, Format, ReadOptions, Scan, ScanError, Units};

/// What a format parser produces, in file units, before the shared checks.
#[derive(Debug, Default)]
pub(crate) struct RawScan {
    pub points: Vec<Point3<f32>>,
    pub normals: Option<Vec<Vector3<f32>>>,
    pub colors: Option<Vec<[u8; 3]>>,
    pub triangles: Vec<[u32; 3]>,
    pub encoding: Option<Encoding>,
}

/// The memory a parse may decode into (see [`crate::Limits::decoded_budget`]), checked
/// from counts before the vectors are allocated.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Budget {
    format: Format,
    input: u64,
    limit: u64,
}

/// Bytes one decoded point takes: position, and normal and colour when kept.
pub(crate) fn point_bytes(normals: bool, colors: bool) -> u64 {
    12 + if normals { 12 } else { 0 } + if colors { 3 } else { 0 }
}

/// Bytes one decoded triangle takes.
pub(crate) const TRIANGLE_BYTES: u64 = 12;

impl Budget {
    pub fn new(format: Format, input_len: usize, limits: &crate::Limits) -> Self {
        Self {
            format,
            input: input_len as u64,
            limit: limits.decoded_budget(input_len as u64),
        }
    }

    /// Fail unless `needed` bytes fit; `what` says what they are for the message.
    pub fn check(&self, needed: u64, what: impl FnOnce() -> String) -> Result<(), ScanError> {
        if needed <= self.limit {
            return Ok(());
        }
        Err(ScanError::TooMuchMemory {
            format: self.format,
            what: what(),
            needed,
            budget: self.limit,
            input: self.input,
        })
    }

    /// [`Self::check`] for `points` points (with the given channels) and `triangles`
    /// triangles, plus `scratch` bytes of working memory.
    pub fn check_scan(
        &self,
        points: u64,
        normals: bool,
        colors: bool,
        triangles: u64,
        scratch: u64,
    ) -> Result<(), ScanError> {
        let needed = points
            .saturating_mul(point_bytes(normals, colors))
            .saturating_add(triangles.saturating_mul(TRIANGLE_BYTES))
            .saturating_add(scratch);
        self.check(needed, || {
            let mut what = format!("{points} points");
            if triangles > 0 {
                what.push_str(&format!(", {triangles} triangles"));
            }
            if scratch > 0 {
                what.push_str(&format!(", {scratch} bytes of working memory"));
            }
            what
        })
    }
}

/// Read a scan file. The format comes from `options.format`, else the file's magic
/// bytes, else its extension, else its content.
pub fn read_path(path: &Path, options: &ReadOptions) -> Result<Scan, ScanError> {
    read_path_named(path, path.file_name().and_then(|n| n.to_str()), options)
}

/// [`read_path`] for a file whose own name says nothing (an upload's temp file):
/// `name_hint` stands in for it. The size is checked before the file is read.
pub fn read_path_named(
    path: &Path,
    name_hint: Option<&str>,
    options: &ReadOptions,
) -> Result<Scan, ScanError> {
    let io_err = |source| ScanError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io_err)?;
    if meta.is_dir() {
        return Err(io_err(std::io::Error::other(
            "it is a directory, not a file",
        )));
    }
    if meta.len() > options.limits.max_bytes {
        return Err(ScanError::FileTooLarge {
            bytes: meta.len(),
            limit: options.limits.max_bytes,
        });
    }
    let bytes = std::fs::read(path).map_err(io_err)?;
    read_bytes(&bytes, name_hint, options)
}

/// Read a scan from memory (an upload). `name_hint` is a file name or extension used
/// when the content itself does not say which format it is.
pub fn read_bytes(
    bytes: &[u8],
    name_hint: Option<&str>,
    options: &ReadOptions,
) -> Result<Scan, ScanError> {
    if !(options.scale >= f32::MIN_POSITIVE as f64 && options.scale <= f32::MAX as f64) {
        return Err(ScanError::InvalidScale(options.scale));
    }
    if bytes.len() as u64 > options.limits.max_bytes {
        return Err(ScanError::FileTooLarge {
            bytes: bytes.len() as u64,
            limit: options.limits.max_bytes,
        });
    }
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(ScanError::Empty);
    }
    let format = match options.format {
        Some(f) => f,
        None => detect_format(bytes, name_hint).ok_or_else(|| ScanError::UnknownFormat {
            name: name_hint.map(str::to_owned),
        })?,
    };
    let raw = match format {
        Format::Ply => ply::read(bytes, &options.limits)?,
        Format::Pcd => pcd::read(bytes, &options.limits)?,
        Format::Obj => obj::read(bytes, &options.limits)?,
        Format::Stl => stl::read(bytes, &options.limits)?,
        Format::Xyz => xyz::read(bytes, &options.limits)?,
    };
    finish(raw, format, options)
}

/// The format of `bytes`: unambiguous magic first (PLY, PCD), then the name's
/// extension, then content sniffing. `None` when nothing matches.
pub fn detect_format(bytes: &[u8], name_hint: Option<&str>) -> Option<Format> {
    if ply::has_magic(bytes) {
        return Some(Format::Ply);
    }
    if pcd::has_magic(bytes) {
        return Some(Format::Pcd);
    }
    if let Some(hint) = name_hint {
        let ext = Path::new(hint)
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or(hint);
        if let Some(f) = Format::from_extension(ext) {
            return Some(f);
        }
    }
    if stl::looks_like(bytes) {
        return Some(Format::Stl);
    }
    if obj::looks_like(bytes) {
        return Some(Format::Obj);
    }
    if xyz::looks_like(bytes) {
        return Some(Format::Xyz);
    }
    None
}

fn finish(mut raw: RawScan, format: Format, options: &ReadOptions) -> Result<Scan, ScanError> {
    let n = raw.points.len();
    debug_assert!(raw.normals.as_ref().is_none_or(|v| v.len() == n));
    debug_assert!(raw.colors.as_ref().is_none_or(|v| v.len() == n));
    if n > options.limits.max_points {
        return Err(ScanError::TooLarge {
            format,
            what: "points",
            count: n as u64,
            limit: options.limits.max_points as u64,
        });
    }
    for (face, t) in raw.triangles.iter().enumerate() {
        if let Some(&bad) = t.iter().find(|&&i| i as usize >= n) {
            return Err(ScanError::IndexOutOfRange {
                format,
                face: face as u64,
                index: bad as i64,
                vertices: n as u64,
            });
        }
    }
    drop_or_reject_non_finite(&mut raw, format, options.drop_non_finite)?;
    if raw.points.is_empty() {
        return Err(ScanError::NoPoints { format });
    }
    if let Some(normals) = &mut raw.normals {
        for v in normals.iter_mut() {
            let len = v.norm();
            if len > 0.0 {
                *v /= len;
            }
        }
    }
    let mut scan = Scan {
        points: raw.points,
        normals: raw.normals,
        colors: raw.colors,
        triangles: raw.triangles,
        format,
        encoding: raw.encoding.unwrap_or(Encoding::Ascii),
        scale: 1.0,
        units_guess: Units::Metres,
    };
    scan.units_guess = Units::guess_from_extent(scan.extent() as f64);
    scan.scale_by(options.scale)?;
    if let Some((lo, hi)) = options.plausible_extent {
        scan.check_extent(lo, hi)?;
    }
    Ok(scan)
}

const NAN_HINT: &str = " (to skip such points, e.g. the missing pixels of an organized PCD cloud, read with drop_non_finite)";

fn drop_or_reject_non_finite(
    raw: &mut RawScan,
    format: Format,
    drop: bool,
) -> Result<(), ScanError> {
    let point_ok = |p: &Point3<f32>| p.coords.iter().all(|c| c.is_finite());
    let normal_ok = |v: &Vector3<f32>| v.iter().all(|c| c.is_finite());
    let bad = |i: usize| {
        !point_ok(&raw.points[i]) || raw.normals.as_ref().is_some_and(|ns| !normal_ok(&ns[i]))
    };
    let Some(first_bad) = (0..raw.points.len()).find(|&i| bad(i)) else {
        return Ok(());
    };
    let what = if point_ok(&raw.points[first_bad]) {
        "normal"
    } else {
        "point"
    };
    if !drop || !raw.triangles.is_empty() {
        let (what, hint) = if raw.triangles.is_empty() {
            (what, NAN_HINT)
        } else {
            (if what == "point" { "vertex" } else { what }, "")
        };
        return Err(ScanError::NonFinite {
            format,
            what,
            index: first_bad as u64,
            hint,
        });
    }
    let keep: Vec<bool> = (0..raw.points.len()).map(|i| !bad(i)).collect();
    let mut k = keep.iter();
    raw.points.retain(|_| *k.next().unwrap_or(&false));
    if let Some(ns) = &mut raw.normals {
        let mut k = keep.iter();
        ns.retain(|_| *k.next().unwrap_or(&false));
    }
    if let Some(cs) = &mut raw.colors {
        let mut k = keep.iter();
        cs.retain(|_| *k.next().unwrap_or(&false));
    }
    Ok(())
}
