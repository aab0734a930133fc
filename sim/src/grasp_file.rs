//! Grasp files for the CLI and the API: JSON, NPZ, or ACRONYM `.h5` (by extension).
//!
//! - JSON: a list of `{"q":[w,x,y,z],"p":[x,y,z]}`, or of 4x4 matrices (rows), or an
//!   object `{"grasps": [...], "labels": [true, ...]}` with either kind of list.
//! - NPZ: an array of shape (N, 4, 4) (homogeneous poses) or (N, 7) (`x y z qw qx qy
//!   qz`) named `grasps`, `transforms` or `poses` (else the first array of such a
//!   shape), and optional labels named `labels` or `success` (N values, non-zero =
//!   success). Little-endian f8/f4/integer/bool arrays, stored or deflated.
//! - `.h5`: ACRONYM (see [`crate::acronym`]): its scale and FleX labels come along.

use std::io::Read;
use std::path::Path;

use capgrasp_models::Grasp;
use nalgebra::Matrix4;
use serde::Deserialize;

use crate::acronym;
use crate::error::SimError;

/// Grasps read from a file, with the labels and scale it carries.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspFile {
    pub grasps: Vec<Grasp>,
    pub labels: Option<Vec<bool>>,
    /// Metres per mesh unit the file says its object has (ACRONYM).
    pub scale: Option<f64>,
    pub object_file: Option<String>,
}

fn bad(path: &Path, reason: impl std::fmt::Display) -> SimError {
    SimError::GraspFile {
        path: path.display().to_string(),
        reason: reason.to_string(),
    }
}

pub fn read(path: &Path) -> Result<GraspFile, SimError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "h5" | "hdf5" => {
            let a = acronym::read(path)?;
            Ok(GraspFile {
                grasps: a.grasps,
                labels: a.labels,
                scale: a.scale,
                object_file: a.object_file,
            })
        }
        "npz" => read_npz(path),
        "json" => {
            let text = std::fs::read_to_string(path).map_err(|e| bad(path, e))?;
            parse_json(&text).map_err(|e| bad(path, e))
        }
        _ => Err(bad(
            path,
            "unknown grasp file type: expected .json, .npz or .h5",
        )),
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum JsonGrasp {
    Pose(Grasp),
    Matrix([[f64; 4]; 4]),
}

#[derive(Deserialize)]
#[serde(untagged)]
enum JsonFile {
    List(Vec<JsonGrasp>),
    Labelled {
        grasps: Vec<JsonGrasp>,
        labels: Option<Vec<bool>>,
    },
}

pub fn parse_json(text: &str) -> Result<GraspFile, String> {
    let file: JsonFile = serde_json::from_str(text).map_err(|_| {
        "expected a JSON list of {\"q\":[w,x,y,z],\"p\":[x,y,z]} or of 4x4 matrices \
         (or {\"grasps\": [...], \"labels\": [...]}) with finite numbers and non-zero quaternions"
            .to_string()
    })?;
    let (list, labels) = match file {
        JsonFile::List(l) => (l, None),
        JsonFile::Labelled { grasps, labels } => (grasps, labels),
    };
    let mut grasps = Vec::with_capacity(list.len());
    for (i, g) in list.into_iter().enumerate() {
        grasps.push(match g {
            JsonGrasp::Pose(g) => g,
            JsonGrasp::Matrix(m) => {
                let flat: Vec<f64> = m.iter().flatten().copied().collect();
                Grasp::from_matrix(&Matrix4::from_row_slice(&flat))
                    .map_err(|e| format!("grasp {i}: {e}"))?
            }
        });
    }
    if let Some(l) = &labels
        && l.len() != grasps.len()
    {
        return Err(format!("{} labels for {} grasps", l.len(), grasps.len()));
    }
    Ok(GraspFile {
        grasps,
        labels,
        scale: None,
        object_file: None,
    })
}

/// A parsed `.npy` array as f64 values with its shape.
struct Npy {
    shape: Vec<usize>,
    values: Vec<f64>,
}

fn parse_npy(bytes: &[u8]) -> Result<Npy, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy array".into());
    }
    let major = bytes[6];
    let (hlen, start) = if major == 1 {
        (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
    } else {
        if bytes.len() < 12 {
            return Err("truncated .npy header".into());
        }
        (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        )
    };
    let header = bytes
        .get(start..start + hlen)
        .ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(header).map_err(|_| "bad .npy header")?;
    let field = |name: &str| -> Result<&str, String> {
        let i = header
            .find(&format!("'{name}'"))
            .ok_or(format!("no {name} in .npy header"))?;
        Ok(header[i + name.len() + 2..]
            .trim_start()
            .trim_start_matches(':')
            .trim_start())
    };
    let descr = field("descr")?;
    let descr = descr
        .trim_start_matches('\'')
        .split('\'')
        .next()
        .unwrap_or("");
    if field("fortran_order")?.starts_with("True") {
        return Err("Fortran-ordered arrays are not supported".into());
    }
    let shape_txt = field("shape")?;
    let shape_txt = &shape_txt[1..shape_txt.find(')').ok_or("bad shape")?];
    let shape: Vec<usize> = shape_txt
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("bad shape entry {s}")))
        .collect::<Result<_, _>>()?;
    let n: usize = shape.iter().product();
    let data = &bytes[start + hlen..];
    let (size, conv): (usize, fn(&[u8]) -> f64) = match descr {
        "<f8" => (8, |b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8]))),
        "<f4" => (4, |b| {
            f32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as f64
        }),
        "<i8" => (8, |b| {
            i64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f64
        }),
        "<i4" => (4, |b| {
            i32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as f64
        }),
        "|b1" | "|u1" => (1, |b| b[0] as f64),
        "|i1" => (1, |b| b[0] as i8 as f64),
        other => return Err(format!("unsupported array type {other}")),
    };
    if data.len() < n * size {
        return Err("the array holds fewer values than its shape says".into());
    }
    Ok(Npy {
        shape,
        values: data[..n * size].chunks_exact(size).map(conv).collect(),
    })
}

fn read_npz(path: &Path) -> Result<GraspFile, SimError> {
    let file = std::fs::File::open(path).map_err(|e| bad(path, e))?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| bad(path, format!("not an NPZ (zip) file: {e}")))?;
    let mut arrays = Vec::new();
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| bad(path, e))?;
        let full = entry
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| format!("entry {i}"));
        let name = full.trim_end_matches(".npy").to_string();
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).map_err(|e| bad(path, e))?;
        arrays.push((
            name,
            parse_npy(&bytes).map_err(|e| bad(path, format!("{full}: {e}")))?,
        ));
    }
    let is_pose = |a: &Npy| matches!(a.shape.as_slice(), [_, 4, 4] | [_, 7]);
    let pick = arrays
        .iter()
        .find(|(n, a)| ["grasps", "transforms", "poses"].contains(&n.as_str()) && is_pose(a))
        .or_else(|| arrays.iter().find(|(_, a)| is_pose(a)))
        .ok_or_else(|| bad(path, "no array of shape (N, 4, 4) or (N, 7) in the NPZ"))?;
    let a = &pick.1;
    let mut grasps = Vec::with_capacity(a.shape[0]);
    let stride: usize = a.shape[1..].iter().product();
    for (i, v) in a.values.chunks_exact(stride).enumerate() {
        let g = if stride == 16 {
            Grasp::from_matrix(&Matrix4::from_row_slice(v))
        } else {
            Grasp::from_wxyz([v[3], v[4], v[5], v[6]], [v[0], v[1], v[2]])
        };
        grasps.push(g.map_err(|e| bad(path, format!("grasp {i}: {e}")))?);
    }
    let labels = arrays
        .iter()
        .find(|(n, _)| n == "labels" || n == "success")
        .map(|(_, l)| {
            if l.values.len() != grasps.len() {
                Err(bad(
                    path,
                    format!("{} labels for {} grasps", l.values.len(), grasps.len()),
                ))
            } else {
                Ok(l.values.iter().map(|v| *v != 0.0).collect())
            }
        })
        .transpose()?;
    Ok(GraspFile {
        grasps,
        labels,
        scale: None,
        object_file: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_forms() {
        let a = parse_json(r#"[{"q":[1,0,0,0],"p":[0.1,0,0]}]"#).unwrap();
        assert_eq!(a.grasps.len(), 1);
        let m = parse_json(
            r#"{"grasps":[[[1,0,0,0.2],[0,1,0,0],[0,0,1,0],[0,0,0,1]]],"labels":[true]}"#,
        )
        .unwrap();
        assert!((m.grasps[0].position.x - 0.2).abs() < 1e-12);
        assert_eq!(m.labels, Some(vec![true]));
        assert!(parse_json(r#"[{"q":[0,0,0,0],"p":[0,0,0]}]"#).is_err());
        assert!(parse_json(r#"{"grasps":[],"labels":[true]}"#).is_err());
        assert!(parse_json("nonsense").is_err());
    }

    fn npy(shape: &str, values: &[f64]) -> Vec<u8> {
        let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((header.len() as u16).to_le_bytes());
        out.extend(header.as_bytes());
        for v in values {
            out.extend(v.to_le_bytes());
        }
        out
    }

    #[test]
    fn npz_round_trip() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.npz");
        let mut z = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        z.start_file("grasps.npy", opts).unwrap();
        z.write_all(&npy(
            "(2, 7)",
            &[
                0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0,
            ],
        ))
        .unwrap();
        z.start_file("labels.npy", opts).unwrap();
        z.write_all(&npy("(2,)", &[1.0, 0.0])).unwrap();
        z.finish().unwrap();
        let f = read(&path).unwrap();
        assert_eq!(f.grasps.len(), 2);
        assert!((f.grasps[1].position.y - 0.2).abs() < 1e-12);
        assert_eq!(f.labels, Some(vec![true, false]));
        std::fs::write(dir.path().join("bad.npz"), b"nope").unwrap();
        assert!(read(&dir.path().join("bad.npz")).is_err());
        assert!(read(&dir.path().join("x.txt")).is_err());
    }
}
