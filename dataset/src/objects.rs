//! Where an object comes from: a procedural shape and seed, or a mesh file with a scale.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::DatasetError;
use crate::families::Family;
use crate::mesh::{Mesh, ObjectMesh};
use crate::procedural::{self, ShapeKind};

/// One object of a dataset, reproducible from this description alone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ObjectSpec {
    Procedural {
        kind: ShapeKind,
        seed: u64,
    },
    /// An object of a shape family ([`crate::families`]).
    Family {
        family: Family,
        seed: u64,
    },
    /// A mesh file (OBJ, STL, PLY); `scale` is metres per file unit.
    File {
        path: PathBuf,
        scale: f64,
    },
}

impl ObjectSpec {
    /// A short name for file names and reports.
    pub fn label(&self) -> String {
        match self {
            ObjectSpec::Procedural { kind, .. } => kind.name().to_string(),
            ObjectSpec::Family { family, .. } => family.name().to_string(),
            ObjectSpec::File { path, .. } => path
                .file_stem()
                .map(|s| {
                    s.to_string_lossy()
                        .chars()
                        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                        .collect()
                })
                .unwrap_or_else(|| "mesh".into()),
        }
    }

    pub fn scale(&self) -> f64 {
        match self {
            ObjectSpec::Procedural { .. } | ObjectSpec::Family { .. } => 1.0,
            ObjectSpec::File { scale, .. } => *scale,
        }
    }

    /// The object's closed parts, in metres.
    pub fn load_parts(&self) -> Result<Vec<Mesh>, DatasetError> {
        match self {
            ObjectSpec::Procedural { kind, seed } => Ok(procedural::generate(*kind, *seed)),
            ObjectSpec::Family { family, seed } => Ok(family.generate(*seed)),
            ObjectSpec::File { path, scale } => Ok(vec![load_mesh_file(path, *scale)?]),
        }
    }

    pub fn load(&self) -> Result<ObjectMesh, DatasetError> {
        let parts = self.load_parts()?;
        ObjectMesh::from_parts(parts).map_err(|e| DatasetError::Mesh {
            what: self.describe(),
            source: e,
        })
    }

    pub fn describe(&self) -> String {
        match self {
            ObjectSpec::Procedural { kind, seed } => {
                format!("procedural {} (seed {seed})", kind.name())
            }
            ObjectSpec::Family { family, seed } => {
                format!("{} family (seed {seed})", family.name())
            }
            ObjectSpec::File { path, scale } => format!("{} (scale {scale})", path.display()),
        }
    }
}

/// Reads a mesh file (OBJ, STL, PLY) scaled to metres, merges duplicated vertices and
/// orients it outward. The mesh must have triangles.
pub fn load_mesh_file(path: &Path, scale: f64) -> Result<Mesh, DatasetError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(DatasetError::BadInput(format!(
            "scale {scale} must be a positive number (metres per file unit)"
        )));
    }
    let scan = capgrasp_scan::read_path(path, &capgrasp_scan::ReadOptions::with_scale(scale))
        .map_err(|e| DatasetError::BadInput(format!("{}: {e}", path.display())))?;
    if scan.triangles.is_empty() {
        return Err(DatasetError::BadInput(format!(
            "{} holds a point cloud, not a mesh",
            path.display()
        )));
    }
    let raw = Mesh::new(scan.points, scan.triangles).map_err(|e| DatasetError::Mesh {
        what: path.display().to_string(),
        source: e,
    })?;
    // Weld at a micrometre: files repeat vertices per face.
    let mut mesh = raw.welded(1e-6);
    mesh.check_indices().map_err(|e| DatasetError::Mesh {
        what: path.display().to_string(),
        source: e,
    })?;
    mesh.orient_outward();
    Ok(mesh)
}

/// Mesh files in a folder (OBJ, STL, PLY), sorted by name.
pub fn mesh_files_in(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| DatasetError::BadInput(format!("cannot list {}: {e}", dir.display())))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "obj" | "stl" | "ply"))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The kinds a procedural object may take, by index; see [`procedural::kind_for_index`].
pub fn procedural_spec(index: usize, seed: u64) -> ObjectSpec {
    ObjectSpec::Procedural {
        kind: procedural::kind_for_index(index),
        seed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blobs vendored for the tests (tests/data/README.md).
    const BLOBS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/objects/random");

    #[test]
    fn vendored_blobs_load_at_graspable_size() {
        let files = mesh_files_in(Path::new(BLOBS)).unwrap();
        assert_eq!(files.len(), 13);
        let mut closed = 0;
        let mut errors = Vec::new();
        let mut unreadable = 0;
        for f in &files {
            let m = match load_mesh_file(f, 0.015) {
                Ok(m) => m,
                Err(e) => {
                    // 168.obj holds NaN vertices: a clear error, not a panic.
                    assert!(f.ends_with("168.obj"), "{}: {e}", f.display());
                    assert!(e.to_string().contains("NaN"), "{e}");
                    unreadable += 1;
                    continue;
                }
            };
            let (lo, hi) = m.bounds();
            let ext = (hi - lo).max();
            assert!((0.05..0.2).contains(&ext), "{}: {ext}", f.display());
            match m.check_closed_oriented() {
                Ok(()) => closed += 1,
                Err(e) => errors.push(format!("{}: {e}", f.display())),
            }
        }
        // Most blobs are watertight once welded; the rest have a few non-manifold edges
        // (still usable: rays and samples only need the surface).
        assert_eq!(unreadable, 1);
        assert!(closed >= 9, "only {closed}/12 closed: {errors:?}");
        eprintln!("{closed}/12 closed; {errors:?}");
    }

    #[test]
    fn bad_files_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.obj");
        std::fs::write(&p, "this is not an obj\n").unwrap();
        assert!(load_mesh_file(&p, 1.0).is_err());
        assert!(load_mesh_file(Path::new("/nonexistent/x.obj"), 1.0).is_err());
        let files = mesh_files_in(Path::new(BLOBS)).unwrap();
        let e = load_mesh_file(&files[0], -1.0).unwrap_err();
        assert!(e.to_string().contains("scale"));
    }
}
