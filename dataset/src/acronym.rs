//! Importing ACRONYM grasp files (`.h5`) and their meshes into a capgrasp dataset.
//!
//! The `.h5` reader is `capgrasp_sim::acronym`. Frames: ACRONYM's poses are the Panda
//! hand frame in the scaled mesh frame. That hand frame is capgrasp's gripper frame
//! (origin at the hand base, fingers open along +x, approach +z; ACRONYM's fingertip
//! markers sit at x = +-0.041, z = 0.112, capgrasp's open pads at x = +-0.040,
//! z up to 0.1122), so the conversion is `capgrasp_sim::acronym::acronym_to_capgrasp()`
//! (the identity) applied on the right, and the object frame is the mesh file's frame
//! times `object/scale`. The test below checks it on the real files by comparing
//! fingertip positions.

use std::path::{Path, PathBuf};

use serde::Serialize;

use capgrasp_models::task::Task;

use crate::camera::{CameraConfig, random_views};
use crate::error::DatasetError;
use crate::format::{
    DecidingStage, FORMAT_VERSION, GraspSource, LabelledGrasp, Manifest, ObjectData, ObjectEntry,
    Split, verdict_code,
};
use crate::mesh::{Mesh, ObjectMesh};
use crate::objects::ObjectSpec;
use crate::seeds;

#[derive(Clone, Debug, Serialize)]
pub struct ImportReport {
    pub out_dir: String,
    pub objects: usize,
    pub grasps: usize,
    pub success_ratio: f64,
}

/// The mesh an ACRONYM file refers to: `object/file` under `meshes` (or beside the
/// `.h5`), or its file name alone there, or the `.h5` file's own stem up to the scale.
pub fn find_mesh(h5: &Path, object_file: Option<&str>, meshes: Option<&Path>) -> Option<PathBuf> {
    let dirs: Vec<PathBuf> = meshes
        .map(Path::to_path_buf)
        .into_iter()
        .chain(h5.parent().map(Path::to_path_buf))
        .collect();
    let mut names: Vec<PathBuf> = Vec::new();
    if let Some(f) = object_file {
        names.push(PathBuf::from(f));
        if let Some(n) = Path::new(f).file_name() {
            names.push(PathBuf::from(n));
        }
    }
    // ACRONYM names files `<Category>_<id>_<scale>.h5` and meshes `<Category>_<id>.obj`.
    if let Some(stem) = h5.file_stem().and_then(|s| s.to_str())
        && let Some((base, _scale)) = stem.rsplit_once('_')
    {
        names.push(PathBuf::from(format!("{base}.obj")));
    }
    dirs.iter()
        .flat_map(|d| names.iter().map(move |n| d.join(n)))
        .find(|p| p.is_file())
}

/// Imports ACRONYM files into a dataset folder (all objects in the train split).
/// Labels are FleX's `object_in_gripper`, stored with stage `imported`.
pub fn import_acronym(
    files: &[PathBuf],
    meshes: Option<&Path>,
    out: &Path,
    views: usize,
    seed: u64,
    task: &dyn Task,
) -> Result<ImportReport, DatasetError> {
    if files.is_empty() {
        return Err(DatasetError::BadInput("no ACRONYM files given".into()));
    }
    let objects_dir = out.join("objects");
    std::fs::create_dir_all(&objects_dir).map_err(|e| DatasetError::io(&objects_dir, e))?;
    let camera = CameraConfig::default();
    let mut entries = Vec::new();
    let (mut grasps_total, mut successes) = (0usize, 0usize);
    for (i, h5) in files.iter().enumerate() {
        task.checkpoint(
            i as f64 / files.len() as f64,
            &format!("importing {}", h5.display()),
        )?;
        let data =
            capgrasp_sim::acronym::read(h5).map_err(|e| DatasetError::BadInput(e.to_string()))?;
        let scale = data
            .scale
            .ok_or_else(|| DatasetError::BadInput(format!("{}: no object/scale", h5.display())))?;
        let mesh_path = find_mesh(h5, data.object_file.as_deref(), meshes).ok_or_else(|| {
            DatasetError::BadInput(format!(
                "{}: cannot find its mesh {:?} (give the folder with --meshes)",
                h5.display(),
                data.object_file
            ))
        })?;
        let mesh = load_unoriented(&mesh_path, scale)?;
        let object = ObjectMesh::single(mesh.clone()).map_err(|e| DatasetError::Mesh {
            what: mesh_path.display().to_string(),
            source: e,
        })?;
        let labels = data
            .labels
            .unwrap_or_else(|| vec![false; data.grasps.len()]);
        let grasps: Vec<LabelledGrasp> = data
            .grasps
            .iter()
            .zip(&labels)
            .map(|(g, &ok)| LabelledGrasp {
                grasp: *g,
                success: ok,
                stage: DecidingStage::Imported,
                verdict: verdict_code("imported"),
                quality: ok as u8 as f32,
                source: GraspSource::Imported,
            })
            .collect();
        grasps_total += grasps.len();
        successes += labels.iter().filter(|l| **l).count();
        let object_seed = seeds::mix(seed, i as u64);
        let spec = ObjectSpec::File {
            path: mesh_path.clone(),
            scale,
        };
        let entry = ObjectEntry {
            name: format!("acronym_{i:04}_{}", spec.label()),
            split: Split::Train,
            source: spec,
            scale,
            seed: object_seed,
            label_stage: capgrasp_sim::Stage::Physics,
        };
        let rendered = random_views(&object, &camera, views, seeds::mix(object_seed, 4));
        ObjectData {
            parts: vec![mesh],
            grasps,
            views: rendered,
        }
        .write(&entry.file(out))?;
        entries.push(entry);
    }
    let manifest = Manifest {
        format: "capgrasp-dataset".into(),
        format_version: FORMAT_VERSION,
        generator_version: crate::procedural::GENERATOR_VERSION,
        writer: format!("capgrasp-dataset {}", env!("CARGO_PKG_VERSION")),
        recipe: serde_json::json!({
            "import": "acronym",
            "files": files,
            "views_per_object": views,
            "camera": camera,
            "seed": seed,
            "gripper_transform": "acronym_to_capgrasp = identity (see capgrasp_sim::acronym)",
        }),
        evaluator: serde_json::json!({"labels": "ACRONYM grasps/qualities/flex/object_in_gripper"}),
        objects: entries,
    };
    manifest.write(out)?;
    let stats = crate::stats::compute(out, &manifest)?;
    crate::stats::write(out, &stats)?;
    Ok(ImportReport {
        out_dir: out.display().to_string(),
        objects: manifest.objects.len(),
        grasps: grasps_total,
        success_ratio: if grasps_total > 0 {
            successes as f64 / grasps_total as f64
        } else {
            0.0
        },
    })
}

/// ShapeNet meshes are often not closed, so their orientation is kept as it is.
fn load_unoriented(path: &Path, scale: f64) -> Result<Mesh, DatasetError> {
    let scan = capgrasp_scan::read_path(path, &capgrasp_scan::ReadOptions::with_scale(scale))
        .map_err(|e| DatasetError::BadInput(format!("{}: {e}", path.display())))?;
    if scan.triangles.is_empty() {
        return Err(DatasetError::BadInput(format!(
            "{} holds no triangles",
            path.display()
        )));
    }
    let m = Mesh::new(scan.points, scan.triangles).map_err(|e| DatasetError::Mesh {
        what: path.display().to_string(),
        source: e,
    })?;
    Ok(m.welded(1e-7))
}

#[cfg(test)]
mod tests {
    use super::*;
    use capgrasp_models::{Grasp, Gripper};
    use capgrasp_sim::acronym::{AcronymGrasps, write};
    use nalgebra::{Matrix4, Point3, UnitQuaternion, Vector3};

    /// ACRONYM's two example objects, vendored in the repository (tests/data/README.md).
    const ACRONYM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/acronym");

    /// ACRONYM's fingertip markers (acronym_tools `create_gripper_marker`), its frame.
    const ACRONYM_TIPS: [[f64; 3]; 2] = [[0.041, 0.0, 0.11217], [-0.041, 0.0, 0.11217]];

    fn our_tips(g: &Grasp, gripper: &Gripper) -> [Point3<f64>; 2] {
        let z = gripper.finger.pad_z_max;
        let x = gripper.max_opening / 2.0;
        [
            g.transform_point(&Point3::new(x, 0.0, z)),
            g.transform_point(&Point3::new(-x, 0.0, z)),
        ]
    }

    #[test]
    fn real_files_import_with_fingers_where_acronym_puts_them() {
        let dir = tempfile::tempdir().unwrap();
        let files: Vec<PathBuf> = [
            "Mug_10f6e09036350e92b3f21f1137c3c347_0.0002682457830986903.h5",
            "Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5",
        ]
        .iter()
        .map(|f| Path::new(ACRONYM).join(f))
        .collect();
        let report = import_acronym(
            &files,
            None,
            dir.path(),
            2,
            1,
            &capgrasp_models::task::Silent,
        )
        .unwrap();
        assert_eq!(report.objects, 2);
        assert_eq!(report.grasps, 4000);
        let ds = crate::format::Dataset::open(dir.path()).unwrap();
        let gripper = Gripper::franka_panda();
        for (entry, h5) in ds.manifest.objects.iter().zip(&files) {
            let data = ds.object(entry).unwrap();
            assert_eq!(data.views.len(), 2);
            // Read the raw matrices independently of the importer.
            let raw = hdf5_pure::File::open(h5)
                .unwrap()
                .dataset("grasps/transforms")
                .unwrap()
                .read_f64()
                .unwrap();
            for (k, g) in data.grasps.iter().enumerate().step_by(97) {
                let m = Matrix4::from_row_slice(&raw[16 * k..16 * k + 16]);
                let theirs = ACRONYM_TIPS.map(|t| {
                    Point3::from((m * Point3::from(Vector3::from(t)).to_homogeneous()).xyz())
                });
                let ours = our_tips(&g.grasp, &gripper);
                for (a, b) in theirs.iter().zip(&ours) {
                    assert!(
                        (a - b).norm() < 1.5e-3,
                        "grasp {k}: ACRONYM tip {a} vs ours {b}"
                    );
                }
            }
            let positive =
                data.grasps.iter().filter(|g| g.success).count() as f64 / data.grasps.len() as f64;
            assert!(positive > 0.5 && positive < 0.85, "label ratio {positive}");
        }
    }

    #[test]
    fn small_written_file_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        // A 4 cm cube mesh in centimetres, with scale 0.01.
        let cube = crate::procedural::cuboid(Vector3::new(2.0, 2.0, 2.0));
        let mut obj = String::new();
        for v in &cube.vertices {
            obj += &format!("v {} {} {}\n", v.x, v.y, v.z);
        }
        for t in &cube.triangles {
            obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        std::fs::write(dir.path().join("cube.obj"), obj).unwrap();
        let top_down = Grasp::new(
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            Vector3::new(0.0, 0.0, 0.02 + 0.1),
        );
        let side = Grasp::new(UnitQuaternion::identity(), Vector3::new(0.0, 0.0, -0.1));
        let h5 = dir.path().join("Cube_abc_0.01.h5");
        write(
            &h5,
            &AcronymGrasps {
                grasps: vec![top_down, side],
                labels: Some(vec![true, false]),
                object_file: Some("meshes/Cube/cube.obj".into()),
                scale: Some(0.01),
            },
        )
        .unwrap();
        let out = dir.path().join("ds");
        let r = import_acronym(
            std::slice::from_ref(&h5),
            None,
            &out,
            1,
            0,
            &capgrasp_models::task::Silent,
        )
        .unwrap();
        assert_eq!((r.objects, r.grasps), (1, 2));
        let ds = crate::format::Dataset::open(&out).unwrap();
        let data = ds.object(&ds.manifest.objects[0]).unwrap();
        let (lo, hi) = data.parts[0].bounds();
        assert!(((hi - lo).max() - 0.04).abs() < 1e-6, "scaled to metres");
        assert_eq!(data.grasps.len(), 2);
        assert!(data.grasps[0].success && !data.grasps[1].success);
        for (got, want) in data.grasps.iter().zip([top_down, side]) {
            assert!(got.grasp.rotation.angle_to(&want.rotation) < 1e-9);
            assert!((got.grasp.position - want.position).norm() < 1e-12);
        }
        // A missing mesh is a clear error.
        std::fs::remove_file(dir.path().join("cube.obj")).unwrap();
        let e = import_acronym(
            &[h5],
            None,
            &dir.path().join("ds2"),
            1,
            0,
            &capgrasp_models::task::Silent,
        )
        .unwrap_err();
        assert!(e.to_string().contains("cannot find its mesh"), "{e}");
    }
}
