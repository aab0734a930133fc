//! `stats.json`: grasps per object, success ratios, and the distribution of approach
//! directions of the successful grasps as the cameras saw them.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::DatasetError;
use crate::format::{Manifest, ObjectData, Split, VERDICTS, write_json_atomic};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub min: f64,
    pub mean: f64,
    pub max: f64,
}

impl Summary {
    fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        Self {
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            mean: values.iter().sum::<f64>() / values.len() as f64,
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SplitStats {
    pub objects: usize,
    pub grasps: usize,
    pub successes: usize,
    pub success_ratio: f64,
    pub views: usize,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Objects in the manifest and objects whose file is complete.
    pub objects: usize,
    pub completed: usize,
    pub train: SplitStats,
    pub held_out: SplitStats,
    pub grasps_per_object: Summary,
    pub views_per_object: Summary,
    /// Successful grasps per object as a ratio.
    pub success_ratio_per_object: Summary,
    /// (grasps, successes) by candidate source.
    pub by_source: BTreeMap<String, [usize; 2]>,
    /// (grasps, successes) by the stage that decided.
    pub by_stage: BTreeMap<String, [usize; 2]>,
    pub verdicts: BTreeMap<String, usize>,
    /// Histogram of the angle between a successful grasp's approach and the camera's
    /// viewing direction (0 = approaching straight away from the camera), over all views,
    /// in `approach_bin_deg` bins from 0 to 180.
    pub approach_bin_deg: f64,
    pub approach_histogram: Vec<usize>,
}

/// Reads every complete object file of a dataset and summarises it.
pub fn compute(root: &Path, manifest: &Manifest) -> Result<Stats, DatasetError> {
    let bin = 15.0;
    let mut s = Stats {
        objects: manifest.objects.len(),
        approach_bin_deg: bin,
        approach_histogram: vec![0; 12],
        ..Default::default()
    };
    let (mut per_obj, mut views_per, mut ratio_per) = (Vec::new(), Vec::new(), Vec::new());
    for entry in &manifest.objects {
        let path = entry.file(root);
        if !path.is_file() {
            continue;
        }
        let data = ObjectData::read(&path)?;
        s.completed += 1;
        let successes = data.grasps.iter().filter(|g| g.success).count();
        let split = match entry.split {
            Split::Train => &mut s.train,
            Split::HeldOut => &mut s.held_out,
        };
        split.objects += 1;
        split.grasps += data.grasps.len();
        split.successes += successes;
        split.views += data.views.len();
        per_obj.push(data.grasps.len() as f64);
        views_per.push(data.views.len() as f64);
        if !data.grasps.is_empty() {
            ratio_per.push(successes as f64 / data.grasps.len() as f64);
        }
        for g in &data.grasps {
            let src = serde_json::to_value(g.source)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default();
            let e = s.by_source.entry(src).or_default();
            e[0] += 1;
            e[1] += g.success as usize;
            let st = serde_json::to_value(g.stage)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default();
            let e = s.by_stage.entry(st).or_default();
            e[0] += 1;
            e[1] += g.success as usize;
            let name = VERDICTS
                .get(g.verdict as usize)
                .copied()
                .unwrap_or("invalid");
            *s.verdicts.entry(name.to_string()).or_default() += 1;
        }
        for v in &data.views {
            for g in data.grasps.iter().filter(|g| g.success) {
                let a = v.cam_from_obj.rotation * g.grasp.approach().into_inner();
                // The camera looks along -z.
                let angle = a.dot(&-Vector3::z()).clamp(-1.0, 1.0).acos().to_degrees();
                let k = ((angle / bin) as usize).min(s.approach_histogram.len() - 1);
                s.approach_histogram[k] += 1;
            }
        }
    }
    for split in [&mut s.train, &mut s.held_out] {
        split.success_ratio = if split.grasps > 0 {
            split.successes as f64 / split.grasps as f64
        } else {
            0.0
        };
    }
    s.grasps_per_object = Summary::of(&per_obj);
    s.views_per_object = Summary::of(&views_per);
    s.success_ratio_per_object = Summary::of(&ratio_per);
    Ok(s)
}

pub fn write(root: &Path, stats: &Stats) -> Result<(), DatasetError> {
    write_json_atomic(
        &root.join("stats.json"),
        &serde_json::to_value(stats).expect("stats serialise"),
    )
}

/// The statistics of a dataset folder (recomputed from its files).
pub fn of_folder(root: &Path) -> Result<Stats, DatasetError> {
    let manifest = Manifest::read(root)?;
    compute(root, &manifest)
}
