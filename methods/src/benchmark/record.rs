//! Stored results: one JSON line per unit, one file per object, written atomically.
//!
//! Layout of a results folder:
//! - `run.json`: the settings every unit shares ([`super::BenchConfig::fingerprint`]);
//! - `objects/<object>.jsonl`: the object's finished units, one [`UnitRecord`] a line;
//! - `summary.json`: the last run's [`super::RunReport`].

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::BenchError;

/// One generated grasp as the benchmark judged it (order: the method's, best first).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspOutcome {
    pub score: f32,
    /// Simulated success.
    pub success: bool,
    /// Whether the approach lies in the unit's cone.
    pub in_cone: bool,
    /// Indices into the object's ground-truth grasps (all in this unit's sector) that
    /// this grasp covers.
    pub covers: Vec<u32>,
    /// Whether the physics stage decided the outcome (the analytic stage passed it):
    /// the grasps a critic must judge beyond collision checking. `None` in records
    /// written before it was stored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics_decided: Option<bool>,
}

/// The result of one (object, method, alpha, sector).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitRecord {
    pub object: String,
    pub method: String,
    pub alpha_deg: f64,
    pub sector: usize,
    pub seed: u64,
    /// Grasps asked for.
    pub requested: usize,
    /// Grasps the method returned.
    pub grasps: usize,
    pub successes: usize,
    /// Successful ground-truth grasps in the sector.
    pub ground_truth: usize,
    /// Of those, how many some generated grasp covers.
    pub covered: usize,
    /// The fraction of its samples in the cone, as the method reports it (methods that
    /// filter report the fraction before filtering, also when they kept nothing);
    /// `None` when the method reported none.
    pub kept_ratio: Option<f64>,
    pub success_rate: Option<f64>,
    /// Area under this unit's success-over-coverage curve; `None` without ground truth.
    pub auc: Option<f64>,
    /// Wall time of the method's sampling call (other units run beside it).
    pub sample_ms: f64,
    /// Wall time of the simulation of this unit's grasps.
    pub eval_ms: f64,
    /// Simulator verdicts by name.
    pub verdicts: BTreeMap<String, usize>,
    /// How spread out the returned grasps are (`None` for fewer than two, and in
    /// records written before it was measured).
    #[serde(default)]
    pub spread: Option<crate::spread::GraspSpread>,
    pub outcomes: Vec<GraspOutcome>,
}

/// What identifies a unit within one object.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct UnitKey {
    pub method: String,
    /// `f64::to_bits` of alpha in degrees.
    pub alpha_bits: u64,
    pub sector: usize,
}

impl UnitKey {
    pub fn new(method: &str, alpha_deg: f64, sector: usize) -> Self {
        Self {
            method: method.to_string(),
            alpha_bits: alpha_deg.to_bits(),
            sector,
        }
    }
}

impl UnitRecord {
    pub fn key(&self) -> UnitKey {
        UnitKey::new(&self.method, self.alpha_deg, self.sector)
    }
}

const RUN_FILE: &str = "run.json";
const SUMMARY_FILE: &str = "summary.json";

/// A results folder opened for one set of settings.
#[derive(Clone, Debug)]
pub struct ResultsDir {
    root: PathBuf,
}

impl ResultsDir {
    /// Creates the folder, or opens it when its `run.json` holds the same settings.
    pub fn open(root: &Path, fingerprint: &serde_json::Value) -> Result<Self, BenchError> {
        let objects = root.join("objects");
        std::fs::create_dir_all(&objects).map_err(|e| BenchError::io(&objects, e))?;
        let run = root.join(RUN_FILE);
        match std::fs::read_to_string(&run) {
            Ok(text) => {
                let stored: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                    BenchError::BadInput(format!("{} is not valid JSON: {e}", run.display()))
                })?;
                if &stored != fingerprint {
                    return Err(BenchError::BadInput(format!(
                        "{} holds results made with other settings ({}); \
                         use another results folder (--out) to run with {}",
                        root.display(),
                        stored,
                        fingerprint
                    )));
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let text = serde_json::to_string_pretty(fingerprint).expect("json serialises");
                write_atomic(&run, (text + "\n").as_bytes())?;
            }
            Err(e) => return Err(BenchError::io(&run, e)),
        }
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `objects/<name>.jsonl`, with characters unsafe in file names replaced by `_`.
    pub fn object_file(&self, object: &str) -> PathBuf {
        let safe: String = object
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        self.root.join("objects").join(format!("{safe}.jsonl"))
    }

    /// `summary.json`: the aggregate of the last run over this folder, for readers that
    /// do not want to aggregate the units themselves.
    pub fn write_summary(&self, summary: &impl Serialize) -> Result<(), BenchError> {
        let text = serde_json::to_string_pretty(summary).expect("summary serialises");
        write_atomic(&self.root.join(SUMMARY_FILE), (text + "\n").as_bytes())
    }

    /// The object's stored units (none when it has no file yet).
    pub fn read_object(&self, object: &str) -> Result<Vec<UnitRecord>, BenchError> {
        let path = self.object_file(object);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(BenchError::io(&path, e)),
        };
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, line)| {
                let r: UnitRecord = serde_json::from_str(line).map_err(|e| {
                    BenchError::BadInput(format!("{} line {}: {e}", path.display(), i + 1))
                })?;
                if r.object != object {
                    return Err(BenchError::BadInput(format!(
                        "{} line {} belongs to object {:?}, not {object:?}",
                        path.display(),
                        i + 1,
                        r.object
                    )));
                }
                Ok(r)
            })
            .collect()
    }

    /// Replaces the object's file with `records` (temporary file, fsync, rename), so a
    /// crash or a cancel leaves either the old or the new file, never half of one.
    pub fn write_object(&self, object: &str, records: &[UnitRecord]) -> Result<(), BenchError> {
        let mut text = Vec::new();
        for r in records {
            serde_json::to_writer(&mut text, r).expect("records serialise");
            text.push(b'\n');
        }
        write_atomic(&self.object_file(object), &text)
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), BenchError> {
    let tmp = path.with_extension("partial");
    let mut f = std::fs::File::create(&tmp).map_err(|e| BenchError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| BenchError::io(&tmp, e))?;
    f.sync_all().map_err(|e| BenchError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| BenchError::io(path, e))
}
