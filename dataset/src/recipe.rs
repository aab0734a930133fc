//! A recipe says which objects a dataset holds and how each is labelled and rendered.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use capgrasp_sim::{EvalConfig, Stage};

use crate::antipodal::AntipodalConfig;
use crate::camera::CameraConfig;
use crate::error::DatasetError;
use crate::families::Family;
use crate::format::{ObjectEntry, Split};
use crate::objects::{self, ObjectSpec};
use crate::seeds;

/// Where some of a dataset's objects come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObjectSource {
    /// `count` procedural objects, the shape kinds in turn.
    Procedural {
        count: usize,
    },
    /// `count` objects of these shape families, the families in turn
    /// ([`crate::families`]).
    Families {
        families: Vec<Family>,
        count: usize,
    },
    /// The mesh files of a folder in name order, after skipping `skip`, at most `limit`.
    Directory {
        path: PathBuf,
        scale: f64,
        #[serde(default)]
        skip: usize,
        #[serde(default)]
        limit: Option<usize>,
        /// Leave out meshes that are not closed and consistently oriented. Default true.
        #[serde(default = "yes")]
        require_closed: bool,
    },
    File {
        path: PathBuf,
        scale: f64,
    },
}

fn yes() -> bool {
    true
}

impl ObjectSource {
    /// Parses the CLI form: `procedural:N`, `families:NAMES:N` (comma-separated family
    /// names, or `training`, `held-out`, `all`), a folder, or a file; `scale` applies
    /// to files.
    pub fn parse(s: &str, scale: f64) -> Result<Self, DatasetError> {
        if let Some(n) = s.strip_prefix("procedural:") {
            let count = n.parse().map_err(|_| {
                DatasetError::BadInput(format!("in {s:?}: {n:?} is not a number of objects"))
            })?;
            return Ok(ObjectSource::Procedural { count });
        }
        if let Some(rest) = s.strip_prefix("families:") {
            let bad = |m: String| DatasetError::BadInput(format!("in {s:?}: {m}"));
            let (names, n) = rest
                .rsplit_once(':')
                .ok_or_else(|| bad("expected families:NAMES:N".into()))?;
            let count = n
                .parse()
                .map_err(|_| bad(format!("{n:?} is not a number of objects")))?;
            let families = match names {
                "training" => Family::training(),
                "held-out" => Family::HELD_OUT.to_vec(),
                "all" => Family::ALL.to_vec(),
                list => list
                    .split(',')
                    .map(|name| {
                        Family::from_name(name).ok_or_else(|| {
                            let known: Vec<&str> = Family::ALL.iter().map(|f| f.name()).collect();
                            bad(format!(
                                "unknown family {name:?} (families: {}; or training, held-out, all)",
                                known.join(", ")
                            ))
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?,
            };
            return Ok(ObjectSource::Families { families, count });
        }
        let path = PathBuf::from(s);
        if path.is_dir() {
            Ok(ObjectSource::Directory {
                path,
                scale,
                skip: 0,
                limit: None,
                require_closed: true,
            })
        } else if path.is_file() {
            Ok(ObjectSource::File { path, scale })
        } else {
            Err(DatasetError::BadInput(format!(
                "{s:?} is neither procedural:N nor an existing mesh file or folder"
            )))
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Recipe {
    /// Root seed: every object's seed derives from it and the object's index.
    pub seed: u64,
    pub train: Vec<ObjectSource>,
    pub held_out: Vec<ObjectSource>,
    /// Labelled candidates per object.
    pub grasps_per_object: usize,
    /// Share of the candidates from antipodal sampling; the rest (and any antipodal
    /// shortfall) are random poses near the surface.
    pub antipodal_fraction: f64,
    /// Random candidates put their pad centre within this distance (m) of the surface.
    pub negative_radius: f64,
    pub views_per_object: usize,
    /// Fused-scan clouds per object (the whole outer surface, as a multi-view scan
    /// gives it), stored after the camera views.
    pub fused_views_per_object: usize,
    /// Noise of fused-scan points, metres (Gaussian per coordinate).
    pub fused_noise: f64,
    pub camera: CameraConfig,
    pub antipodal: AntipodalConfig,
    /// The evaluator (capgrasp-sim) configuration; its seed is replaced per object.
    pub evaluator: EvalConfig,
    /// Share of objects labelled with the physics stage after the analytic one; the
    /// others are labelled analytically only (`stage` is recorded per object).
    pub physics_fraction: f64,
}

impl Default for Recipe {
    fn default() -> Self {
        Self {
            seed: 0,
            train: Vec::new(),
            held_out: Vec::new(),
            grasps_per_object: 500,
            antipodal_fraction: 0.8,
            negative_radius: 0.02,
            views_per_object: 20,
            fused_views_per_object: 0,
            fused_noise: 0.0005,
            camera: CameraConfig::default(),
            antipodal: AntipodalConfig::default(),
            evaluator: EvalConfig::default(),
            physics_fraction: 1.0,
        }
    }
}

impl Recipe {
    /// The documented default (docs/datasets.md): procedural objects only, so it needs no
    /// files: 220 for training (20 of each shape kind), 44 held out (4 of each, seeds
    /// from the held-out stream), 500 grasps and 20 views each.
    pub fn default_recipe() -> Self {
        let kinds = crate::procedural::ShapeKind::ALL.len();
        Self {
            train: vec![ObjectSource::Procedural { count: 20 * kinds }],
            held_out: vec![ObjectSource::Procedural { count: 4 * kinds }],
            // Hand search: most antipodal pairs admit a collision-free roll; without it
            // three in four candidates collide and positives are scarce.
            antipodal: AntipodalConfig {
                collision_free_tries: 8,
                ..AntipodalConfig::default()
            },
            ..Self::default()
        }
    }

    /// The shape-family recipe behind the generalisation suite (docs/datasets.md):
    /// `train_count` objects of the training families; held out, `held_out_per_family`
    /// objects of every held-out family ([`Family::HELD_OUT`], never trained on) and
    /// as many objects again of unseen seeds of the training families (in turn). Each object gets camera views and
    /// fused-scan clouds, so both kinds of input are trained and tested.
    pub fn generalisation(train_count: usize, held_out_per_family: usize) -> Self {
        let training = Family::training();
        Self {
            train: vec![ObjectSource::Families {
                families: training.clone(),
                count: train_count,
            }],
            held_out: vec![
                ObjectSource::Families {
                    families: Family::HELD_OUT.to_vec(),
                    count: held_out_per_family * Family::HELD_OUT.len(),
                },
                ObjectSource::Families {
                    count: held_out_per_family * Family::HELD_OUT.len(),
                    families: training,
                },
            ],
            grasps_per_object: 400,
            // The physics stage costs ~15x the analytic one per object (its convex
            // decomposition); the analytic stage agrees with FleX about as well
            // (docs/simulation.md), so a share of objects gets physics labels.
            physics_fraction: 0.3,
            views_per_object: 8,
            fused_views_per_object: 4,
            antipodal: AntipodalConfig {
                collision_free_tries: 8,
                ..AntipodalConfig::default()
            },
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), DatasetError> {
        let bad = |m: String| Err(DatasetError::BadInput(m));
        if self.train.is_empty() && self.held_out.is_empty() {
            return bad("the recipe has no objects".into());
        }
        if self.grasps_per_object == 0 || self.grasps_per_object > 1_000_000 {
            return bad(format!(
                "grasps per object {} must be in 1..=1000000",
                self.grasps_per_object
            ));
        }
        if self.fused_views_per_object > 10_000 {
            return bad(format!(
                "fused views per object {} must be at most 10000",
                self.fused_views_per_object
            ));
        }
        if !(self.fused_noise >= 0.0 && self.fused_noise <= 0.01) {
            return bad(format!(
                "fused_noise {} must be in [0, 0.01] m",
                self.fused_noise
            ));
        }
        for src in self.train.iter().chain(&self.held_out) {
            if let ObjectSource::Families { families, .. } = src
                && families.is_empty()
            {
                return bad("a families source names no family".into());
            }
        }
        if self.views_per_object > 10_000 {
            return bad(format!(
                "views per object {} must be at most 10000",
                self.views_per_object
            ));
        }
        if !(0.0..=1.0).contains(&self.antipodal_fraction)
            || !(0.0..=1.0).contains(&self.physics_fraction)
        {
            return bad("antipodal_fraction and physics_fraction must be in [0, 1]".into());
        }
        if !(self.negative_radius >= 0.0 && self.negative_radius <= 0.2) {
            return bad(format!(
                "negative_radius {} must be in [0, 0.2] m",
                self.negative_radius
            ));
        }
        self.camera.validate().map_err(DatasetError::BadInput)?;
        self.evaluator
            .validate()
            .map_err(|e| DatasetError::BadInput(format!("evaluator: {e}")))?;
        Ok(())
    }

    /// The objects in order, with names, splits, seeds and label stages, and the
    /// folder files left out (unreadable, or not closed when that is required).
    pub fn expand(&self) -> Result<(Vec<ObjectEntry>, Vec<Excluded>), DatasetError> {
        let mut out = Vec::new();
        let mut excluded = Vec::new();
        for (split, sources) in [
            (Split::Train, &self.train),
            (Split::HeldOut, &self.held_out),
        ] {
            let split_name = match split {
                Split::Train => "train",
                Split::HeldOut => "held_out",
            };
            let split_seed = seeds::stream(self.seed, split_name);
            let mut procedural_index = 0usize;
            let mut family_index = 0usize;
            let mut specs = Vec::new();
            for src in sources {
                match src {
                    ObjectSource::Procedural { count } => {
                        for _ in 0..*count {
                            let seed = seeds::mix(split_seed ^ 0x9a0c, procedural_index as u64);
                            specs.push(objects::procedural_spec(procedural_index, seed));
                            procedural_index += 1;
                        }
                    }
                    ObjectSource::Families { families, count } => {
                        for i in 0..*count {
                            let seed = seeds::mix(split_seed ^ 0xfa31, family_index as u64);
                            specs.push(ObjectSpec::Family {
                                family: families[i % families.len()],
                                seed,
                            });
                            family_index += 1;
                        }
                    }
                    ObjectSource::Directory {
                        path,
                        scale,
                        skip,
                        limit,
                        require_closed,
                    } => {
                        if !path.is_dir() {
                            return Err(missing(path, "mesh folder"));
                        }
                        let files = objects::mesh_files_in(path)?;
                        if files.is_empty() {
                            return Err(DatasetError::BadInput(format!(
                                "{} holds no OBJ, STL or PLY files",
                                path.display()
                            )));
                        }
                        let take = limit.unwrap_or(usize::MAX);
                        let mut taken = 0;
                        for p in files.into_iter().skip(*skip) {
                            if taken >= take {
                                break;
                            }
                            let verdict = objects::load_mesh_file(&p, *scale).and_then(|m| {
                                if *require_closed {
                                    m.check_closed_oriented().map_err(|e| DatasetError::Mesh {
                                        what: p.display().to_string(),
                                        source: e,
                                    })
                                } else {
                                    Ok(())
                                }
                            });
                            match verdict {
                                Ok(()) => {
                                    specs.push(ObjectSpec::File {
                                        path: p,
                                        scale: *scale,
                                    });
                                    taken += 1;
                                }
                                Err(e) => excluded.push(Excluded {
                                    path: p,
                                    reason: e.to_string(),
                                }),
                            }
                        }
                    }
                    ObjectSource::File { path, scale } => {
                        if !path.is_file() {
                            return Err(missing(path, "mesh file"));
                        }
                        specs.push(ObjectSpec::File {
                            path: path.clone(),
                            scale: *scale,
                        })
                    }
                }
            }
            for (i, spec) in specs.into_iter().enumerate() {
                let seed = seeds::mix(split_seed, i as u64);
                let physics =
                    (seeds::mix(seed, 0xf00d) as f64) < self.physics_fraction * u64::MAX as f64;
                let stage = match (self.evaluator.stage, physics) {
                    (Stage::Analytic, _) | (_, false) => Stage::Analytic,
                    (s, true) => s,
                };
                out.push(ObjectEntry {
                    name: format!("{split_name}_{i:04}_{}", spec.label()),
                    split,
                    scale: spec.scale(),
                    source: spec,
                    seed,
                    label_stage: stage,
                });
            }
        }
        Ok((out, excluded))
    }
}

/// A mesh source of a recipe that is not on this machine.
fn missing(path: &Path, what: &str) -> DatasetError {
    DatasetError::BadInput(format!(
        "the recipe's {what} {} does not exist: a recipe that names mesh files needs them \
         on this machine (put them there or change the path; the default recipe needs none)",
        path.display()
    ))
}

/// A folder file that [`Recipe::expand`] left out, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Excluded {
    pub path: PathBuf,
    pub reason: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural::ShapeKind;

    #[test]
    fn the_default_recipe_needs_no_files() {
        let recipe = Recipe::default_recipe();
        recipe.validate().unwrap();
        assert!(
            recipe
                .train
                .iter()
                .chain(&recipe.held_out)
                .all(|s| matches!(s, ObjectSource::Procedural { .. })),
            "{recipe:?}"
        );
        let (objects, excluded) = recipe.expand().unwrap();
        assert!(excluded.is_empty());
        let split = |s: Split| objects.iter().filter(move |o| o.split == s);
        assert_eq!(split(Split::Train).count(), 220);
        assert_eq!(split(Split::HeldOut).count(), 44);
        for kind in ShapeKind::ALL {
            let of_kind = |s| {
                split(s)
                    .filter(
                        |o| matches!(o.source, ObjectSpec::Procedural { kind: k, .. } if k == kind),
                    )
                    .count()
            };
            assert_eq!(of_kind(Split::Train), 20, "{}", kind.name());
            assert_eq!(of_kind(Split::HeldOut), 4, "{}", kind.name());
        }
        assert_eq!(recipe.antipodal.collision_free_tries, 8);
    }

    #[test]
    fn a_recipe_naming_missing_meshes_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let gone = dir.path().join("meshes");
        for (source, what) in [
            (
                ObjectSource::Directory {
                    path: gone.clone(),
                    scale: 0.015,
                    skip: 0,
                    limit: None,
                    require_closed: true,
                },
                "mesh folder",
            ),
            (
                ObjectSource::File {
                    path: gone.join("a.obj"),
                    scale: 1.0,
                },
                "mesh file",
            ),
        ] {
            let recipe = Recipe {
                train: vec![ObjectSource::Procedural { count: 1 }],
                held_out: vec![source],
                ..Recipe::default()
            };
            let err = recipe.expand().unwrap_err();
            assert!(err.is_bad_input(), "{err}");
            let msg = err.to_string();
            assert!(
                msg.contains(&format!("the recipe's {what} {}", gone.display()))
                    && msg.contains("does not exist"),
                "{msg}"
            );
        }
    }
}
