//! The on-disk dataset: a folder with `manifest.json`, `stats.json` and one `.npz` per
//! object under `objects/`. See `docs/datasets.md` for the layout and a numpy example.
//!
//! Per-object arrays (M grasps, V views, N points per view; object frame in metres):
//! - `mesh_vertices` f4 (K, 3), `mesh_triangles` u4 (T, 3), `mesh_part_triangles` u4 (P,):
//!   the object's closed parts concatenated, with each part's triangle count;
//! - `grasp_quaternion` f8 (M, 4) scalar-first `[w, x, y, z]`, `grasp_position` f8 (M, 3):
//!   gripper poses in the object frame (capgrasp gripper frame: origin at the hand base,
//!   fingers along +x, approach +z);
//! - `grasp_success` u1 (M,), `grasp_stage` u1 (M,) ([`DecidingStage`]), `grasp_verdict`
//!   u1 (M,) ([`verdict_code`]), `grasp_quality` f4 (M,), `grasp_source` u1 (M,) ([`GraspSource`]);
//! - `view_points` f4 (V, N, 3): centred partial clouds in the camera frame (x right, y up,
//!   looking along -z); `view_rotation` f8 (V, 4) `[w, x, y, z]` and `view_translation` f8 (V, 3):
//!   the object-to-camera transform; `view_centroid` f8 (V, 3): the camera-frame mean
//!   subtracted from `view_points`; `view_visible_pixels` u4 (V,).
//!
//! A grasp g (object frame) in view v's cloud frame is `T(-centroid) * cam_from_obj * g`.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use capgrasp_models::Grasp;

use crate::camera::View;
use crate::error::DatasetError;
use crate::mesh::Mesh;
use crate::npz::{Data, Npz};

/// Version of the folder layout and array names; readers reject other versions.
pub const FORMAT_VERSION: u32 = 1;

/// Which part of the evaluation decided a label.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum DecidingStage {
    /// Collision, empty closing or friction test (parry3d).
    Analytic = 0,
    /// The dynamic shake test (rapier3d).
    Physics = 1,
    /// The grasp could not be evaluated (non-finite numbers).
    Input = 2,
    /// The label came with imported data (ACRONYM's FleX simulation).
    Imported = 3,
}

impl DecidingStage {
    pub fn from_code(c: u8) -> Option<Self> {
        [Self::Analytic, Self::Physics, Self::Input, Self::Imported]
            .into_iter()
            .find(|s| *s as u8 == c)
    }
}

/// How a candidate was generated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum GraspSource {
    Antipodal = 0,
    RandomNearSurface = 1,
    Imported = 2,
}

impl GraspSource {
    pub fn from_code(c: u8) -> Option<Self> {
        [Self::Antipodal, Self::RandomNearSurface, Self::Imported]
            .into_iter()
            .find(|s| *s as u8 == c)
    }
}

/// Verdict names by code, as stored in `grasp_verdict` (see `capgrasp_sim::Verdict`).
pub const VERDICTS: [&str; 10] = [
    "collision",
    "empty",
    "no_force_closure",
    "force_closure",
    "no_grip",
    "lost",
    "slipped",
    "held",
    "invalid",
    "imported",
];

/// The `grasp_verdict` code of a verdict name; unknown names map to "invalid".
pub fn verdict_code(name: &str) -> u8 {
    VERDICTS.iter().position(|v| *v == name).unwrap_or(8) as u8
}

/// One labelled grasp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabelledGrasp {
    pub grasp: Grasp,
    pub success: bool,
    pub stage: DecidingStage,
    pub verdict: u8,
    /// The evaluator's quality in [0, 1] (the label itself for imported grasps).
    pub quality: f32,
    pub source: GraspSource,
}

/// Everything stored for one object.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectData {
    pub parts: Vec<Mesh>,
    pub grasps: Vec<LabelledGrasp>,
    pub views: Vec<View>,
}

fn quat_coords(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = q.quaternion();
    [c.w, c.i, c.j, c.k]
}

/// Rebuilds a stored quaternion bit-for-bit (no renormalisation), checking it is unit.
fn quat_from(c: &[f64]) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(c[0], c[1], c[2], c[3]);
    ((q.norm() - 1.0).abs() < 1e-6).then(|| UnitQuaternion::new_unchecked(q))
}

impl ObjectData {
    /// The object's parts as one triangle soup in metres (f64, as the simulator takes
    /// it): what the simulator grasps when it labels, relabels or benchmarks.
    pub fn merged_parts(&self) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
        let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
        for part in &self.parts {
            let base = vertices.len() as u32;
            vertices.extend(part.vertices.iter().map(|v| v.cast::<f64>()));
            triangles.extend(part.triangles.iter().map(|t| t.map(|i| i + base)));
        }
        (vertices, triangles)
    }

    pub fn to_npz(&self) -> Npz {
        let mut z = Npz::default();
        let mut verts = Vec::new();
        let mut tris = Vec::new();
        let mut counts = Vec::new();
        let mut base = 0u32;
        for p in &self.parts {
            verts.extend(p.vertices.iter().flat_map(|v| [v.x, v.y, v.z]));
            tris.extend(p.triangles.iter().flat_map(|t| t.map(|i| i + base)));
            counts.push(p.triangles.len() as u32);
            base += p.vertices.len() as u32;
        }
        z.insert("mesh_vertices", vec![verts.len() / 3, 3], Data::F32(verts));
        z.insert("mesh_triangles", vec![tris.len() / 3, 3], Data::U32(tris));
        z.insert("mesh_part_triangles", vec![counts.len()], Data::U32(counts));
        let m = self.grasps.len();
        let g = &self.grasps;
        z.insert(
            "grasp_quaternion",
            vec![m, 4],
            Data::F64(
                g.iter()
                    .flat_map(|g| quat_coords(&g.grasp.rotation))
                    .collect(),
            ),
        );
        z.insert(
            "grasp_position",
            vec![m, 3],
            Data::F64(g.iter().flat_map(|g| g.grasp.position_array()).collect()),
        );
        z.insert(
            "grasp_success",
            vec![m],
            Data::U8(g.iter().map(|g| g.success as u8).collect()),
        );
        z.insert(
            "grasp_stage",
            vec![m],
            Data::U8(g.iter().map(|g| g.stage as u8).collect()),
        );
        z.insert(
            "grasp_verdict",
            vec![m],
            Data::U8(g.iter().map(|g| g.verdict).collect()),
        );
        z.insert(
            "grasp_quality",
            vec![m],
            Data::F32(g.iter().map(|g| g.quality).collect()),
        );
        z.insert(
            "grasp_source",
            vec![m],
            Data::U8(g.iter().map(|g| g.source as u8).collect()),
        );
        let v = self.views.len();
        let n = self.views.first().map_or(0, |w| w.cloud.len());
        z.insert(
            "view_points",
            vec![v, n, 3],
            Data::F32(
                self.views
                    .iter()
                    .flat_map(|w| w.cloud.iter().flat_map(|p| [p.x, p.y, p.z]))
                    .collect(),
            ),
        );
        z.insert(
            "view_rotation",
            vec![v, 4],
            Data::F64(
                self.views
                    .iter()
                    .flat_map(|w| quat_coords(&w.cam_from_obj.rotation))
                    .collect(),
            ),
        );
        let t = |w: &View| {
            let t = w.cam_from_obj.translation.vector;
            [t.x, t.y, t.z]
        };
        z.insert(
            "view_translation",
            vec![v, 3],
            Data::F64(self.views.iter().flat_map(t).collect()),
        );
        z.insert(
            "view_centroid",
            vec![v, 3],
            Data::F64(
                self.views
                    .iter()
                    .flat_map(|w| [w.centroid.x, w.centroid.y, w.centroid.z])
                    .collect(),
            ),
        );
        z.insert(
            "view_visible_pixels",
            vec![v],
            Data::U32(self.views.iter().map(|w| w.visible_pixels as u32).collect()),
        );
        z
    }

    pub fn from_npz(z: &Npz, path: &Path) -> Result<Self, DatasetError> {
        let bad = |r: String| DatasetError::format(path, r);
        let get = |name: &str| z.get(name).map_err(|e| bad(e.to_string()));
        let f32s = |name: &str, cols: usize| -> Result<(usize, Vec<f32>), DatasetError> {
            let a = get(name)?;
            match &a.data {
                Data::F32(v)
                    if a.shape.len() >= 2 && *a.shape.last().unwrap() == cols
                        || (cols == 1 && a.shape.len() == 1) =>
                {
                    Ok((a.shape[0], v.clone()))
                }
                _ => Err(bad(format!(
                    "{name} must be float32 with {cols} columns, found shape {:?}",
                    a.shape
                ))),
            }
        };
        let f64s = |name: &str, cols: usize| -> Result<(usize, Vec<f64>), DatasetError> {
            let a = get(name)?;
            match &a.data {
                Data::F64(v) if a.shape.len() == 2 && a.shape[1] == cols => {
                    Ok((a.shape[0], v.clone()))
                }
                _ => Err(bad(format!(
                    "{name} must be float64 of shape (n, {cols}), found {:?}",
                    a.shape
                ))),
            }
        };
        let u8s = |name: &str| -> Result<Vec<u8>, DatasetError> {
            match &get(name)?.data {
                Data::U8(v) => Ok(v.clone()),
                _ => Err(bad(format!("{name} must be uint8"))),
            }
        };
        let u32s = |name: &str| -> Result<Vec<u32>, DatasetError> {
            match &get(name)?.data {
                Data::U32(v) => Ok(v.clone()),
                _ => Err(bad(format!("{name} must be uint32"))),
            }
        };
        // Mesh parts.
        let (_, verts) = f32s("mesh_vertices", 3)?;
        let tris = u32s("mesh_triangles")?;
        let counts = u32s("mesh_part_triangles")?;
        let vertices: Vec<Point3<f32>> = verts
            .chunks_exact(3)
            .map(|c| Point3::new(c[0], c[1], c[2]))
            .collect();
        let triangles: Vec<[u32; 3]> = tris.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        if counts.iter().map(|&c| c as usize).sum::<usize>() != triangles.len() {
            return Err(bad(
                "mesh_part_triangles does not add up to the triangle count".into(),
            ));
        }
        let mut parts = Vec::new();
        let mut start = 0usize;
        for &c in &counts {
            let part_tris = &triangles[start..start + c as usize];
            start += c as usize;
            // Each part's vertices are a contiguous range.
            let lo = part_tris.iter().flatten().copied().min().unwrap_or(0);
            let hi = part_tris
                .iter()
                .flatten()
                .copied()
                .max()
                .map_or(0, |m| m + 1);
            if hi as usize > vertices.len() {
                return Err(bad("a triangle refers to a missing vertex".into()));
            }
            parts.push(Mesh {
                vertices: vertices[lo as usize..hi as usize].to_vec(),
                triangles: part_tris.iter().map(|t| t.map(|i| i - lo)).collect(),
            });
        }
        // Grasps.
        let (m, q) = f64s("grasp_quaternion", 4)?;
        let (m2, p) = f64s("grasp_position", 3)?;
        let success = u8s("grasp_success")?;
        let stage = u8s("grasp_stage")?;
        let verdict = u8s("grasp_verdict")?;
        let (_, quality) = f32s("grasp_quality", 1)?;
        let source = u8s("grasp_source")?;
        if [
            m2,
            success.len(),
            stage.len(),
            verdict.len(),
            quality.len(),
            source.len(),
        ]
        .iter()
        .any(|&k| k != m)
        {
            return Err(bad("the grasp arrays have different lengths".into()));
        }
        let mut grasps = Vec::with_capacity(m);
        for i in 0..m {
            let rot = quat_from(&q[4 * i..4 * i + 4])
                .ok_or_else(|| bad(format!("grasp {i} has a non-unit quaternion")))?;
            grasps.push(LabelledGrasp {
                grasp: Grasp::new(rot, Vector3::new(p[3 * i], p[3 * i + 1], p[3 * i + 2])),
                success: success[i] != 0,
                stage: DecidingStage::from_code(stage[i])
                    .ok_or_else(|| bad(format!("grasp {i}: unknown stage {}", stage[i])))?,
                verdict: verdict[i],
                quality: quality[i],
                source: GraspSource::from_code(source[i])
                    .ok_or_else(|| bad(format!("grasp {i}: unknown source {}", source[i])))?,
            });
        }
        // Views.
        let pts = get("view_points")?;
        let (v, n, cloud) = match (&pts.data, pts.shape.as_slice()) {
            (Data::F32(c), [v, n, 3]) => (*v, *n, c),
            _ => {
                return Err(bad(format!(
                    "view_points must be float32 of shape (V, N, 3), found {:?}",
                    pts.shape
                )));
            }
        };
        let (v1, rot) = f64s("view_rotation", 4)?;
        let (v2, tr) = f64s("view_translation", 3)?;
        let (v3, cen) = f64s("view_centroid", 3)?;
        let visible = u32s("view_visible_pixels")?;
        if [v1, v2, v3, visible.len()].iter().any(|&k| k != v) {
            return Err(bad("the view arrays have different lengths".into()));
        }
        let mut views = Vec::with_capacity(v);
        for i in 0..v {
            let r = quat_from(&rot[4 * i..4 * i + 4])
                .ok_or_else(|| bad(format!("view {i} has a non-unit rotation")))?;
            let t = Translation3::new(tr[3 * i], tr[3 * i + 1], tr[3 * i + 2]);
            views.push(View {
                cloud: cloud[3 * n * i..3 * n * (i + 1)]
                    .chunks_exact(3)
                    .map(|c| Point3::new(c[0], c[1], c[2]))
                    .collect(),
                cam_from_obj: Isometry3::from_parts(t, r),
                centroid: Vector3::new(cen[3 * i], cen[3 * i + 1], cen[3 * i + 2]),
                visible_pixels: visible[i] as usize,
            });
        }
        Ok(Self {
            parts,
            grasps,
            views,
        })
    }

    /// Writes the object file atomically: a temporary file in the same folder, then a rename.
    pub fn write(&self, path: &Path) -> Result<(), DatasetError> {
        let tmp = path.with_extension("npz.partial");
        let file = std::fs::File::create(&tmp).map_err(|e| DatasetError::io(&tmp, e))?;
        let w = self
            .to_npz()
            .write_to(std::io::BufWriter::new(file))
            .map_err(|e| DatasetError::Npz {
                path: tmp.display().to_string(),
                source: e,
            })?;
        let file = w
            .into_inner()
            .map_err(|e| DatasetError::io(&tmp, e.into_error()))?;
        file.sync_all().map_err(|e| DatasetError::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| DatasetError::io(path, e))
    }

    pub fn read(path: &Path) -> Result<Self, DatasetError> {
        let file = std::fs::File::open(path).map_err(|e| DatasetError::io(path, e))?;
        let z = Npz::read_from(std::io::BufReader::new(file)).map_err(|e| DatasetError::Npz {
            path: path.display().to_string(),
            source: e,
        })?;
        Self::from_npz(&z, path)
    }
}

/// Which set an object belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Train,
    HeldOut,
}

/// One object's entry in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectEntry {
    /// Unique name; the object file is `objects/<name>.npz`.
    pub name: String,
    pub split: Split,
    pub source: crate::objects::ObjectSpec,
    /// Metres per mesh unit applied to the source (1 for procedural objects).
    pub scale: f64,
    /// Seed of this object's candidates, views and labels.
    pub seed: u64,
    /// The evaluator stages that labelled it (`analytic` or `both`).
    pub label_stage: capgrasp_sim::Stage,
}

impl ObjectEntry {
    pub fn file(&self, root: &Path) -> PathBuf {
        root.join("objects").join(format!("{}.npz", self.name))
    }
}

/// `manifest.json`: what the dataset is and how to make it again.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always "capgrasp-dataset".
    pub format: String,
    pub format_version: u32,
    /// [`crate::procedural::GENERATOR_VERSION`] at generation.
    pub generator_version: u32,
    /// The crate version that wrote it.
    pub writer: String,
    /// The recipe, as given (with defaults filled in).
    pub recipe: serde_json::Value,
    /// The evaluator's configuration used for the labels (null for imports without labels).
    pub evaluator: serde_json::Value,
    pub objects: Vec<ObjectEntry>,
}

impl Manifest {
    pub fn read(dir: &Path) -> Result<Self, DatasetError> {
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path).map_err(|e| DatasetError::io(&path, e))?;
        let m: Manifest =
            serde_json::from_str(&text).map_err(|e| DatasetError::format(&path, e.to_string()))?;
        if m.format != "capgrasp-dataset" {
            return Err(DatasetError::format(
                &path,
                format!("format is {:?}, not \"capgrasp-dataset\"", m.format),
            ));
        }
        if m.format_version != FORMAT_VERSION {
            return Err(DatasetError::format(
                &path,
                format!(
                    "format version {} is not supported (this reader: {FORMAT_VERSION})",
                    m.format_version
                ),
            ));
        }
        Ok(m)
    }

    pub fn write(&self, dir: &Path) -> Result<(), DatasetError> {
        write_json_atomic(
            &dir.join("manifest.json"),
            &serde_json::to_value(self).expect("manifest serialises"),
        )
    }

    pub fn split(&self, split: Split) -> impl Iterator<Item = &ObjectEntry> {
        self.objects.iter().filter(move |o| o.split == split)
    }
}

pub(crate) fn write_json_atomic(
    path: &Path,
    value: &serde_json::Value,
) -> Result<(), DatasetError> {
    let tmp = path.with_extension("json.partial");
    let text = serde_json::to_string_pretty(value).expect("json serialises");
    std::fs::write(&tmp, text + "\n").map_err(|e| DatasetError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| DatasetError::io(path, e))
}

/// A dataset folder opened for reading.
pub struct Dataset {
    pub root: PathBuf,
    pub manifest: Manifest,
}

impl Dataset {
    pub fn open(root: &Path) -> Result<Self, DatasetError> {
        Ok(Self {
            root: root.to_path_buf(),
            manifest: Manifest::read(root)?,
        })
    }

    /// Reads one object's data.
    pub fn object(&self, entry: &ObjectEntry) -> Result<ObjectData, DatasetError> {
        ObjectData::read(&entry.file(&self.root))
    }

    /// Entries whose object file exists (generation may still be running).
    pub fn completed(&self) -> impl Iterator<Item = &ObjectEntry> {
        self.manifest
            .objects
            .iter()
            .filter(|e| e.file(&self.root).is_file())
    }
}
