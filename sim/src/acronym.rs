//! Reading (and, for tests and tools, writing) ACRONYM grasp files (`.h5`).
//!
//! Layout used: `grasps/transforms` (N x 4 x 4 gripper poses in the scaled mesh frame,
//! metres), `grasps/qualities/flex/object_in_gripper` (N success labels from FleX),
//! `object/file` (the mesh path, relative to the ACRONYM root) and `object/scale`
//! (metres per mesh unit).
//!
//! Gripper frame: ACRONYM's Panda frame and capgrasp's are the same frame (origin at the
//! hand base, fingers open along +x, approach +z). ACRONYM's collision mesh spans palm
//! z -0.026..0.066 and fingers x +-[0.040, 0.066], z 0.0585..0.1122, which is exactly
//! capgrasp's palm and open finger boxes; the data confirm it (see
//! `docs/simulation.md`: with the identity transform the pads of the positive grasps
//! close on the object from both sides). [`acronym_to_capgrasp`] is therefore the
//! identity, kept as a named transform so that a change of convention stays one line.

use std::path::Path;

use capgrasp_models::Grasp;
use nalgebra::{Isometry3, Matrix4};

use crate::error::SimError;

/// Pose of capgrasp's gripper frame in ACRONYM's gripper frame (identity, see above):
/// `capgrasp_pose = acronym_pose * acronym_to_capgrasp()`.
pub fn acronym_to_capgrasp() -> Isometry3<f64> {
    Isometry3::identity()
}

/// What an ACRONYM file holds that the evaluation needs.
#[derive(Clone, Debug, PartialEq)]
pub struct AcronymGrasps {
    /// Gripper poses (capgrasp frame) in the scaled object frame.
    pub grasps: Vec<Grasp>,
    /// FleX's `object_in_gripper` labels, if present.
    pub labels: Option<Vec<bool>>,
    /// `object/file`, if present.
    pub object_file: Option<String>,
    /// `object/scale` (metres per mesh unit), if present.
    pub scale: Option<f64>,
}

fn read_err(path: &Path, reason: impl std::fmt::Display) -> SimError {
    SimError::Acronym {
        path: path.display().to_string(),
        reason: reason.to_string(),
    }
}

/// Reads an ACRONYM `.h5` grasp file.
pub fn read(path: &Path) -> Result<AcronymGrasps, SimError> {
    let file = hdf5_pure::File::open(path).map_err(|e| read_err(path, e))?;
    let ds = file
        .dataset("grasps/transforms")
        .map_err(|e| read_err(path, format!("no grasps/transforms dataset ({e})")))?;
    let shape = ds.shape().map_err(|e| read_err(path, e))?;
    if shape.len() != 3 || shape[1] != 4 || shape[2] != 4 {
        return Err(read_err(
            path,
            format!("grasps/transforms has shape {shape:?}, expected N x 4 x 4"),
        ));
    }
    let values = ds.read_f64().map_err(|e| read_err(path, e))?;
    let n = shape[0] as usize;
    if values.len() != n * 16 {
        return Err(read_err(
            path,
            "grasps/transforms holds fewer values than its shape says",
        ));
    }
    let mut grasps = Vec::with_capacity(n);
    for (i, m) in values.chunks_exact(16).enumerate() {
        // Row-major 4x4 as h5py writes numpy arrays.
        let m = Matrix4::from_row_slice(m);
        let g = Grasp::from_matrix(&m).map_err(|e| read_err(path, format!("grasp {i}: {e}")))?;
        grasps.push(Grasp::from_isometry(
            &(g.isometry() * acronym_to_capgrasp()),
        ));
    }
    let labels = match file.dataset("grasps/qualities/flex/object_in_gripper") {
        Ok(ds) => {
            let v = ds.read_f64().map_err(|e| read_err(path, e))?;
            if v.len() != n {
                return Err(read_err(path, format!("{} labels for {n} grasps", v.len())));
            }
            Some(v.iter().map(|x| *x > 0.5).collect())
        }
        Err(_) => None,
    };
    let object_file = file
        .dataset("object/file")
        .ok()
        .and_then(|d| d.read_string().ok())
        .and_then(|v| v.into_iter().next());
    let scale = file
        .dataset("object/scale")
        .ok()
        .and_then(|d| d.read_f64().ok())
        .and_then(|v| v.first().copied())
        .filter(|s| s.is_finite() && *s > 0.0);
    Ok(AcronymGrasps {
        grasps,
        labels,
        object_file,
        scale,
    })
}

/// Writes grasps in ACRONYM's layout (for tests, and to hand data to ACRONYM tools).
pub fn write(path: &Path, data: &AcronymGrasps) -> Result<(), SimError> {
    let werr = |reason: String| SimError::AcronymWrite {
        path: path.display().to_string(),
        reason,
    };
    let mut b = hdf5_pure::FileBuilder::new();
    let inv = acronym_to_capgrasp().inverse();
    let mut values = Vec::with_capacity(data.grasps.len() * 16);
    for g in &data.grasps {
        let m = (g.isometry() * inv).to_homogeneous();
        for r in 0..4 {
            for c in 0..4 {
                values.push(m[(r, c)]);
            }
        }
    }
    let mut grasps = b.create_group("grasps");
    grasps
        .create_dataset("transforms")
        .with_f64_data(&values)
        .with_shape(&[data.grasps.len() as u64, 4, 4]);
    if let Some(labels) = &data.labels {
        if labels.len() != data.grasps.len() {
            return Err(SimError::LabelCount {
                grasps: data.grasps.len(),
                labels: labels.len(),
            });
        }
        let mut q = grasps.create_group("qualities");
        let mut flex = q.create_group("flex");
        let l: Vec<f64> = labels.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect();
        flex.create_dataset("object_in_gripper")
            .with_f64_data(&l)
            .with_shape(&[l.len() as u64]);
        q.add_group(flex.finish());
        grasps.add_group(q.finish());
    }
    b.add_group(grasps.finish());
    let mut object = b.create_group("object");
    if let Some(f) = &data.object_file {
        object
            .create_dataset("file")
            .with_vlen_strings(&[f.as_str()]);
    }
    if let Some(s) = data.scale {
        object
            .create_dataset("scale")
            .with_f64_data(&[s])
            .with_shape(&[1]);
    }
    b.add_group(object.finish());
    b.write(path).map_err(|e| werr(e.to_string()))
}
