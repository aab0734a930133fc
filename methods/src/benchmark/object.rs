//! A benchmark object: the mesh the simulator grasps, the cloud the samplers see, and
//! the successful ground-truth grasps coverage is measured against.

use std::path::Path;

use capgrasp_dataset::format::{Dataset, ObjectEntry, Split};
use capgrasp_models::Grasp;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::method::{ObjectInput, TriangleMesh};
use crate::sectors::{SECTOR_COUNT, sector_of};

use super::error::BenchError;

/// One object, with two frames: the object frame (mesh, simulator) and the sampling
/// frame (the cloud, the sectors, the cones, generated and ground-truth grasps for
/// coverage). For dataset objects the sampling frame is the first rendered view's
/// centred camera frame, so sectors are about the camera's up (+y) as in the paper.
pub struct BenchObject {
    pub name: String,
    pub mesh: capgrasp_sim::ObjectMesh,
    /// Sampling frame from object frame.
    pub sample_from_object: Isometry3<f64>,
    /// What the samplers see, sampling frame.
    pub input: ObjectInput,
    /// Successful ground-truth grasps, sampling frame.
    pub ground_truth: Vec<Grasp>,
    /// Indices into `ground_truth` of the grasps whose approach is in each sector.
    ground_truth_by_sector: Vec<Vec<u32>>,
}

impl BenchObject {
    /// `ground_truth` must be in the sampling frame. Normals for the cloud are estimated
    /// once here when not given, so methods that need them do not redo it per unit.
    pub fn new(
        name: impl Into<String>,
        mesh: capgrasp_sim::ObjectMesh,
        sample_from_object: Isometry3<f64>,
        mut input: ObjectInput,
        ground_truth: Vec<Grasp>,
    ) -> Result<Self, BenchError> {
        let name = name.into();
        if name.is_empty() {
            return Err(BenchError::BadInput("an object needs a name".into()));
        }
        if input.cloud.is_empty() {
            return Err(BenchError::BadInput(format!(
                "object {name} has an empty cloud"
            )));
        }
        if let Some(n) = &input.normals
            && n.len() != input.cloud.len()
        {
            return Err(BenchError::BadInput(format!(
                "object {name}: {} points but {} normals",
                input.cloud.len(),
                n.len()
            )));
        }
        if input.normals.is_none() {
            input.normals = Some(crate::antipodal::estimate_normals(&input.cloud, 16));
        }
        let mut ground_truth_by_sector = vec![Vec::new(); SECTOR_COUNT];
        for (i, g) in ground_truth.iter().enumerate() {
            if !g.is_finite() {
                return Err(BenchError::BadInput(format!(
                    "object {name}: ground-truth grasp {i} has non-finite numbers"
                )));
            }
            ground_truth_by_sector[sector_of(&g.approach())].push(i as u32);
        }
        Ok(Self {
            name,
            mesh,
            sample_from_object,
            input,
            ground_truth,
            ground_truth_by_sector,
        })
    }

    /// Indices into [`Self::ground_truth`] of the grasps in `sector`.
    pub fn ground_truth_in(&self, sector: usize) -> &[u32] {
        &self.ground_truth_by_sector[sector]
    }
}

/// What the samplers see of a dataset object.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CloudSource {
    /// The first rendered (partial, noisy) view: the paper's setting.
    #[default]
    View,
    /// Points sampled uniformly over the whole mesh surface, with face normals, in the
    /// same frame as the view (for samplers that need both sides of an object).
    Surface,
    /// What a fused multi-view scan gives a user: [`FUSED_POINTS`] points over the
    /// whole outer surface with [`FUSED_NOISE_M`] of Gaussian noise, no normals and no
    /// mesh, in the same frame as the view.
    Fused,
}

/// Points of a [`CloudSource::Surface`] cloud.
pub const SURFACE_POINTS: usize = 2048;
/// Points of a [`CloudSource::Fused`] cloud (what `capgrasp sample` gets from a scan).
pub const FUSED_POINTS: usize = 4096;
/// Per-coordinate noise of a [`CloudSource::Fused`] cloud, metres.
pub const FUSED_NOISE_M: f64 = 0.0005;

impl std::str::FromStr for CloudSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "view" => Ok(Self::View),
            "surface" => Ok(Self::Surface),
            "fused" => Ok(Self::Fused),
            _ => Err(format!(
                "unknown cloud source {s:?}: use view, surface or fused"
            )),
        }
    }
}

/// Which held-out objects `--objects N` takes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectPick {
    /// The first N in manifest order.
    #[default]
    First,
    /// N spread evenly over the manifest order, so a short run mixes the dataset's
    /// kinds of object (the default recipe lists procedural objects before meshes).
    Spread,
}

impl std::str::FromStr for ObjectPick {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "first" => Ok(Self::First),
            "spread" => Ok(Self::Spread),
            _ => Err(format!("unknown object pick {s:?}: use first or spread")),
        }
    }
}

/// Indices of the `n` objects (all when `None` or more than `total`) that `pick` takes
/// out of `total`, ascending and distinct.
pub fn pick_indices(total: usize, n: Option<usize>, pick: ObjectPick) -> Vec<usize> {
    let n = n.unwrap_or(total).min(total);
    match pick {
        ObjectPick::First => (0..n).collect(),
        ObjectPick::Spread => (0..n).map(|i| i * total / n).collect(),
    }
}

/// The held-out objects of a dataset folder (manifest order), at most `max_objects`
/// of them, chosen by `pick`.
/// Each contributes a cloud (`source`) in its first view's frame and its successful
/// labelled grasps as ground truth. Objects whose file is not written yet are skipped.
pub fn load_held_out(
    dir: &Path,
    max_objects: Option<usize>,
    pick: ObjectPick,
    source: CloudSource,
) -> Result<Vec<BenchObject>, BenchError> {
    load_held_out_where(dir, max_objects, pick, source, &|_| true)
}

/// [`load_held_out`] restricted to the held-out entries `keep` accepts (e.g. the
/// objects of some shape families).
pub fn load_held_out_where(
    dir: &Path,
    max_objects: Option<usize>,
    pick: ObjectPick,
    source: CloudSource,
    keep: &dyn Fn(&ObjectEntry) -> bool,
) -> Result<Vec<BenchObject>, BenchError> {
    let dataset = Dataset::open(dir).map_err(|e| BenchError::BadInput(e.to_string()))?;
    let held_out: Vec<_> = dataset
        .completed()
        .filter(|e| e.split == Split::HeldOut && keep(e))
        .collect();
    let entries: Vec<_> = pick_indices(held_out.len(), max_objects, pick)
        .into_iter()
        .map(|i| held_out[i])
        .collect();
    if entries.is_empty() {
        return Err(BenchError::BadInput(format!(
            "{} has no held-out objects (with a written object file)",
            dir.display()
        )));
    }
    entries
        .into_iter()
        .map(|entry| {
            let data = dataset
                .object(entry)
                .map_err(|e| BenchError::BadInput(e.to_string()))?;
            let view = data.views.first().ok_or_else(|| {
                BenchError::BadInput(format!("object {} has no rendered view", entry.name))
            })?;
            let (vertices, triangles) = data.merged_parts();
            let frame = view.view_from_obj();
            let input = match source {
                CloudSource::View => ObjectInput {
                    cloud: view.cloud.clone(),
                    normals: None,
                    mesh: None,
                },
                CloudSource::Fused => {
                    let v32: Vec<Point3<f32>> = vertices.iter().map(|v| v.cast()).collect();
                    let (points, _) =
                        capgrasp_scan::sample_surface(&v32, &triangles, FUSED_POINTS, entry.seed);
                    let mut rng = ChaCha8Rng::seed_from_u64(entry.seed ^ 0xf05e_d5ca);
                    let noise = Normal::new(0.0, FUSED_NOISE_M).expect("finite sigma");
                    ObjectInput {
                        cloud: points
                            .iter()
                            .map(|p| {
                                let q = frame * p.cast::<f64>();
                                (q + Vector3::from_fn(|_, _| noise.sample(&mut rng))).cast()
                            })
                            .collect(),
                        normals: None,
                        mesh: None,
                    }
                }
                CloudSource::Surface => {
                    let v32: Vec<Point3<f32>> = vertices.iter().map(|v| v.cast()).collect();
                    let (points, normals) =
                        capgrasp_scan::sample_surface(&v32, &triangles, SURFACE_POINTS, entry.seed);
                    let to_frame = |p: &Point3<f32>| (frame * p.cast::<f64>()).cast::<f32>();
                    ObjectInput {
                        cloud: points.iter().map(to_frame).collect(),
                        normals: Some(
                            normals
                                .iter()
                                .map(|n| (frame.rotation * n.cast::<f64>()).cast())
                                .collect(),
                        ),
                        mesh: Some(TriangleMesh {
                            vertices: v32.iter().map(to_frame).collect(),
                            triangles: triangles.clone(),
                        }),
                    }
                }
            };
            let mesh = capgrasp_sim::ObjectMesh::new(vertices, triangles)
                .map_err(|e| BenchError::BadInput(format!("object {}: {e}", entry.name)))?;
            let ground_truth = data
                .grasps
                .iter()
                .filter(|g| g.success)
                .map(|g| g.grasp.transformed_by(&frame))
                .collect();
            BenchObject::new(entry.name.clone(), mesh, frame, input, ground_truth)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_takes_a_prefix_and_spread_strides_over_everything() {
        assert_eq!(pick_indices(5, Some(3), ObjectPick::First), vec![0, 1, 2]);
        assert_eq!(
            pick_indices(42, Some(4), ObjectPick::Spread),
            vec![0, 10, 21, 31]
        );
        assert_eq!(pick_indices(3, None, ObjectPick::Spread), vec![0, 1, 2]);
        assert_eq!(pick_indices(3, Some(9), ObjectPick::First), vec![0, 1, 2]);
        assert!(pick_indices(0, Some(2), ObjectPick::Spread).is_empty());
    }

    #[test]
    fn spread_indices_are_distinct_ascending_and_in_range() {
        for total in 1..60 {
            for n in 1..=total {
                let idx = pick_indices(total, Some(n), ObjectPick::Spread);
                assert_eq!(idx.len(), n);
                assert!(idx.windows(2).all(|w| w[0] < w[1]), "{total} {n}");
                assert!(idx.iter().all(|&i| i < total));
            }
        }
    }
}
