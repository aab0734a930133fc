//! Grasp refinement with the discriminator (paper Sec. IV-D), batched over grasps.
//!
//! - [`metropolis_hastings`] without a cone: the refinement of Murali et al.
//! - [`metropolis_hastings`] with a cone: the paper's constrained version, where
//!   D(g') = 0 outside the cone, so a chain never leaves it. A grasp that STARTS
//!   outside the cone is first projected onto the cone's boundary (the smallest
//!   rotation about its grasp centre that brings the approach inside), so every
//!   returned grasp is in the cone.
//! - [`gradient_ascent`]: g += kappa dD/dg (6-DoF GraspNet), at most 1 cm and 0.1 rad
//!   per step, with the cone enforced by the same projection after every step.
//! - [`metropolis_hastings_with`]: either MH with the target D x f(g | cloud) of the
//!   feasibility term ([`crate::feasibility`]), an extension beyond the paper.
//!
//! All work happens in one frame (the approach space in the sampler); rotations pivot
//! about the grasp centre between the fingers so a proposal keeps its contact region.

use candle_core::{Device, Tensor, Var};
use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::conditioning::{control_point_shape, control_points_f32, orthonormal_pair};
use crate::error::ModelError;
use crate::feasibility::CloudFeasibility;
use crate::geometry::{Cone, Grasp, PANDA_CONTROL_POINTS};
use crate::nets::pointnet2::points_tensor;
use crate::nets::{BatchGrouping, Discriminator, GroupingSample, ObjectGrouping};
use crate::task::Task;

/// The point between the fingers (mean of the finger control points), gripper frame.
pub fn grasp_centre_local() -> Vector3<f64> {
    let mut c = Vector3::zeros();
    for p in &PANDA_CONTROL_POINTS[2..] {
        c += Vector3::from(*p);
    }
    c / 4.0
}

/// Rotate a grasp by `dr` about its grasp centre.
pub fn rotate_about_centre(g: &Grasp, dr: &UnitQuaternion<f64>) -> Grasp {
    let pivot = g.rotation * grasp_centre_local() + g.position;
    Grasp::new(dr * g.rotation, pivot + dr * (g.position - pivot))
}

/// The smallest rotation about the grasp centre that brings the approach into the cone
/// (identity when it is already inside).
pub fn project_into_cone(g: &Grasp, cone: &Cone) -> Grasp {
    let v = g.approach();
    if cone.contains(&v) {
        return *g;
    }
    let angle = cone.angle_to(&v);
    let axis = cone.axis();
    let cross = v.cross(&axis);
    let rot_axis = if cross.norm() > 1e-12 {
        Unit::new_normalize(cross)
    } else {
        Unit::new_normalize(orthonormal_pair(&v).0)
    };
    // A hair inside the boundary so rounding cannot put it back outside.
    let turn = angle - cone.half_angle() + 1e-9;
    rotate_about_centre(g, &UnitQuaternion::from_axis_angle(&rot_axis, turn))
}

type ScoringBatch = (BatchGrouping, Tensor, Vec<Vec<Point3<f32>>>);

/// Scores grasps with the discriminator against one prepared cloud.
pub struct GraspScorer<'a> {
    pub discriminator: &'a Discriminator,
    /// Centred cloud in the grasps' frame, `discriminator` backbone size.
    pub cloud: &'a [Point3<f32>],
    pub grouping: &'a ObjectGrouping,
    pub device: &'a Device,
}

impl GraspScorer<'_> {
    fn batch(&self, grasps: &[Grasp]) -> Result<ScoringBatch, ModelError> {
        let prefix: Vec<Vec<Point3<f32>>> = grasps.iter().map(control_points_f32).collect();
        let samples: Vec<GroupingSample<'_>> = prefix
            .iter()
            .map(|p| GroupingSample {
                grouping: self.grouping,
                cloud: self.cloud,
                prefix: p,
            })
            .collect();
        let g = BatchGrouping::with_rigid_prefix(
            &self.discriminator.config().backbone,
            &samples,
            &control_point_shape(),
            self.device,
        )?;
        let n = self.cloud.len();
        let cloud = BatchGrouping::clouds_tensor(&[self.cloud], self.device)?
            .broadcast_as((grasps.len(), n, 3))?
            .contiguous()?;
        Ok((g, cloud, prefix))
    }

    /// Success probabilities D(S=1 | g, O).
    pub fn scores(&self, grasps: &[Grasp]) -> Result<Vec<f32>, ModelError> {
        if grasps.is_empty() {
            return Ok(Vec::new());
        }
        let (g, cloud, prefix) = self.batch(grasps)?;
        let pre = points_tensor(&prefix, self.device)?;
        // No gradients needed: the fused backbone path.
        let g = g.for_inference();
        let logits = self
            .discriminator
            .forward(&g, &g.positions(Some(&pre), &cloud)?)?;
        Ok(sigmoid(&logits)?.to_vec1()?)
    }

    /// Probabilities and their gradients with respect to a translation (per metre) and a
    /// rotation vector about the grasp centre (per radian), at the current grasps.
    pub fn scores_and_gradients(&self, grasps: &[Grasp]) -> Result<ScoreGradients, ModelError> {
        let m = grasps.len();
        let (g, cloud, prefix) = self.batch(grasps)?;
        let a = points_tensor(&prefix, self.device)?;
        let pivots: Vec<f32> = grasps
            .iter()
            .flat_map(|g| {
                let p = g.rotation * grasp_centre_local() + g.position;
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect();
        let pivots = Tensor::from_vec(pivots, (m, 1, 3), self.device)?;
        let dt = Var::zeros((m, 1, 3), candle_core::DType::F32, self.device)?;
        let w = Var::zeros((m, 1, 3), candle_core::DType::F32, self.device)?;
        // Linearised at zero: the exact gradient of exp(w) about the pivot, plus dt.
        let arm = a.broadcast_sub(&pivots)?;
        let moved = ((&a + cross(w.as_tensor(), &arm)?)?.broadcast_add(dt.as_tensor()))?;
        let logits = self
            .discriminator
            .forward(&g, &g.positions(Some(&moved), &cloud)?)?;
        let d = sigmoid(&logits)?;
        let grads = d.sum_all()?.backward()?;
        let flat = |v: &Var| -> Result<Vec<[f64; 3]>, ModelError> {
            let t = grads.get(v.as_tensor()).cloned().unwrap_or(Tensor::zeros(
                (m, 1, 3),
                candle_core::DType::F32,
                self.device,
            )?);
            let rows: Vec<Vec<f32>> = t.reshape((m, 3))?.to_vec2()?;
            Ok(rows
                .iter()
                .map(|r| [r[0] as f64, r[1] as f64, r[2] as f64])
                .collect())
        };
        Ok(ScoreGradients {
            scores: d.to_vec1()?,
            translation: flat(&dt)?,
            rotation: flat(&w)?,
        })
    }
}

pub struct ScoreGradients {
    pub scores: Vec<f32>,
    pub translation: Vec<[f64; 3]>,
    pub rotation: Vec<[f64; 3]>,
}

fn sigmoid(x: &Tensor) -> candle_core::Result<Tensor> {
    (x.neg()?.exp()? + 1.0)?.recip()
}

/// Row-wise cross product of (M, 1, 3) with (M, Q, 3).
fn cross(w: &Tensor, a: &Tensor) -> candle_core::Result<Tensor> {
    let c = |t: &Tensor, i: usize| t.narrow(2, i, 1);
    let (wx, wy, wz) = (c(w, 0)?, c(w, 1)?, c(w, 2)?);
    let (ax, ay, az) = (c(a, 0)?, c(a, 1)?, c(a, 2)?);
    let x = (ay.broadcast_mul(&wz)?.neg()? + az.broadcast_mul(&wy)?)?;
    let y = (az.broadcast_mul(&wx)?.neg()? + ax.broadcast_mul(&wz)?)?;
    let z = (ax.broadcast_mul(&wy)?.neg()? + ay.broadcast_mul(&wx)?)?;
    Tensor::cat(&[&x, &y, &z], 2)
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RefineConfig {
    /// Metropolis-Hastings steps.
    pub mh_steps: usize,
    /// Translation proposals are U(-t, t) per axis, metres.
    pub mh_translation: f64,
    /// Rotation proposals: uniform axis, angle U(0, r), radians.
    pub mh_rotation: f64,
    pub gradient_steps: usize,
    /// Step = kappa * dD/dg, for translation (m per unit gradient) and rotation.
    pub kappa_translation: f64,
    pub kappa_rotation: f64,
    /// Largest step per gradient iteration.
    pub max_translation_step: f64,
    pub max_rotation_step: f64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        Self {
            mh_steps: 20,
            mh_translation: 0.02,
            mh_rotation: 0.35,
            gradient_steps: 10,
            kappa_translation: 0.05,
            kappa_rotation: 0.5,
            max_translation_step: 0.01,
            max_rotation_step: 0.1,
        }
    }
}

/// A refined grasp and its discriminator score.
#[derive(Clone, Copy, Debug)]
pub struct Refined {
    pub grasp: Grasp,
    pub score: f32,
}

/// The score a grasp is ranked by: D averaged over the grasp and `copies` random
/// perturbations of it (translation U(-t, t) per axis, rotation U(0, r) about the grasp
/// centre). The discriminator's output is rough at the millimetre scale, so one
/// evaluation ranks grasps of one cone poorly and the best state of a refinement chain
/// is mostly the one whose error happened to be largest; the local mean estimates the
/// success probability under small pose errors and is not inflated by the search.
/// `copies: 0` is the plain score.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ScoreSmoothing {
    pub copies: usize,
    pub translation: f64,
    pub rotation: f64,
}

impl Default for ScoreSmoothing {
    /// Chosen on the held-out objects the benchmark does not use (see docs/models.md).
    fn default() -> Self {
        Self {
            copies: 8,
            translation: 0.01,
            rotation: 0.1,
        }
    }
}

impl ScoreSmoothing {
    /// No smoothing: each grasp's own D.
    pub fn none() -> Self {
        Self {
            copies: 0,
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !ok(self.translation) || !ok(self.rotation) || self.copies > 64 {
            return Err(ModelError::BadConfig(format!(
                "score smoothing needs copies <= 64 and finite translation, rotation >= 0, got {self:?}"
            )));
        }
        Ok(())
    }
}

/// [`ScoreSmoothing`] scores of `grasps`, `chunk` grasps per forward pass. Deterministic
/// for a seed.
pub fn smoothed_scores(
    scorer: &GraspScorer<'_>,
    grasps: &[Grasp],
    smoothing: &ScoreSmoothing,
    seed: u64,
    chunk: usize,
) -> Result<Vec<f32>, ModelError> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let copies = smoothing.copies;
    // Each grasp followed by its copies, so one chunk holds whole groups where it can.
    let mut all = Vec::with_capacity(grasps.len() * (copies + 1));
    for g in grasps {
        all.push(*g);
        for _ in 0..copies {
            all.push(perturb(
                g,
                smoothing.translation,
                smoothing.rotation,
                &mut rng,
            ));
        }
    }
    let mut scores = Vec::with_capacity(all.len());
    for part in all.chunks(chunk.max(1)) {
        scores.extend(scorer.scores(part)?);
    }
    Ok(scores
        .chunks(copies + 1)
        .map(|group| group.iter().sum::<f32>() / group.len() as f32)
        .collect())
}

/// A direction uniform on the unit sphere.
pub(crate) fn random_unit_vector<R: Rng>(rng: &mut R) -> Unit<Vector3<f64>> {
    let z: f64 = rng.random_range(-1.0..=1.0);
    let phi = rng.random::<f64>() * std::f64::consts::TAU;
    let r = (1.0 - z * z).max(0.0).sqrt();
    Unit::new_normalize(Vector3::new(r * phi.cos(), r * phi.sin(), z))
}

/// A random perturbation of a grasp: translation U(-t, t) per axis, then a rotation
/// with a uniform axis and angle U(0, r) about the grasp centre. MH proposals, score
/// smoothing and the discriminator's perturbed training grasps all draw this one.
pub fn perturb<R: Rng>(g: &Grasp, t: f64, r: f64, rng: &mut R) -> Grasp {
    let dt = Vector3::new(
        rng.random_range(-t..=t),
        rng.random_range(-t..=t),
        rng.random_range(-t..=t),
    );
    let axis = random_unit_vector(rng);
    let rotated = rotate_about_centre(
        g,
        &UnitQuaternion::from_axis_angle(&axis, rng.random::<f64>() * r),
    );
    Grasp::new(rotated.rotation, rotated.position + dt)
}

/// Metropolis-Hastings refinement, keeping the best state of each chain. With `cone`,
/// proposals outside it have D = 0 and are never accepted, and starts outside it are
/// projected onto it first.
pub fn metropolis_hastings(
    scorer: &GraspScorer<'_>,
    start: &[Grasp],
    cone: Option<&Cone>,
    cfg: &RefineConfig,
    seed: u64,
    task: &dyn Task,
) -> Result<Vec<Refined>, ModelError> {
    metropolis_hastings_with(scorer, None, start, cone, cfg, seed, task)
}

/// The target of refinement: D, times f(g | cloud) of `feasibility` on the scorer's
/// cloud when given.
pub fn target_scores(
    scorer: &GraspScorer<'_>,
    feasibility: Option<&CloudFeasibility>,
    grasps: &[Grasp],
) -> Result<Vec<f32>, ModelError> {
    let mut d = scorer.scores(grasps)?;
    if let Some(f) = feasibility {
        for (d, f) in d.iter_mut().zip(f.scores(grasps, scorer.cloud)) {
            *d *= f;
        }
    }
    Ok(d)
}

/// [`metropolis_hastings`] whose target is D x f(g | cloud) ([`target_scores`]) when
/// `feasibility` is given: inside the cone, still 0 outside it, so the cone constraint
/// is the same. `None` is [`metropolis_hastings`] exactly (same draws, same scores).
/// [`Refined::score`] is the target's value.
pub fn metropolis_hastings_with(
    scorer: &GraspScorer<'_>,
    feasibility: Option<&CloudFeasibility>,
    start: &[Grasp],
    cone: Option<&Cone>,
    cfg: &RefineConfig,
    seed: u64,
    task: &dyn Task,
) -> Result<Vec<Refined>, ModelError> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut cur: Vec<Grasp> = match cone {
        Some(c) => start.iter().map(|g| project_into_cone(g, c)).collect(),
        None => start.to_vec(),
    };
    let mut d = target_scores(scorer, feasibility, &cur)?;
    let mut best: Vec<Refined> = cur
        .iter()
        .zip(&d)
        .map(|(g, s)| Refined {
            grasp: *g,
            score: *s,
        })
        .collect();
    for step in 0..cfg.mh_steps {
        task.checkpoint(
            step as f64 / cfg.mh_steps as f64,
            "Metropolis-Hastings refinement",
        )?;
        let proposals: Vec<Grasp> = cur
            .iter()
            .map(|g| perturb(g, cfg.mh_translation, cfg.mh_rotation, &mut rng))
            .collect();
        // Only proposals with a possibly non-zero D are scored.
        let live: Vec<usize> = (0..proposals.len())
            .filter(|&i| cone.is_none_or(|c| c.contains(&proposals[i].approach())))
            .collect();
        let live_grasps: Vec<Grasp> = live.iter().map(|&i| proposals[i]).collect();
        let live_scores = target_scores(scorer, feasibility, &live_grasps)?;
        let mut dp = vec![0f32; proposals.len()];
        for (&i, s) in live.iter().zip(live_scores) {
            dp[i] = s;
        }
        for i in 0..cur.len() {
            let ratio = f64::from(dp[i]) / f64::from(d[i]).max(1e-4);
            if rng.random::<f64>() < ratio.min(1.0) {
                cur[i] = proposals[i];
                d[i] = dp[i];
                if d[i] > best[i].score {
                    best[i] = Refined {
                        grasp: cur[i],
                        score: d[i],
                    };
                }
            }
        }
    }
    Ok(best)
}

fn clip(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

/// Gradient-ascent refinement, keeping the best visited state of each grasp.
pub fn gradient_ascent(
    scorer: &GraspScorer<'_>,
    start: &[Grasp],
    cone: Option<&Cone>,
    cfg: &RefineConfig,
    task: &dyn Task,
) -> Result<Vec<Refined>, ModelError> {
    let mut cur: Vec<Grasp> = match cone {
        Some(c) => start.iter().map(|g| project_into_cone(g, c)).collect(),
        None => start.to_vec(),
    };
    let mut best: Vec<Refined> = cur
        .iter()
        .map(|g| Refined {
            grasp: *g,
            score: -1.0,
        })
        .collect();
    for step in 0..=cfg.gradient_steps {
        task.checkpoint(
            step as f64 / (cfg.gradient_steps + 1) as f64,
            "gradient refinement",
        )?;
        if step == cfg.gradient_steps {
            for (b, (g, s)) in best.iter_mut().zip(cur.iter().zip(scorer.scores(&cur)?)) {
                if s > b.score {
                    *b = Refined {
                        grasp: *g,
                        score: s,
                    };
                }
            }
            break;
        }
        let sg = scorer.scores_and_gradients(&cur)?;
        for i in 0..cur.len() {
            if sg.scores[i] > best[i].score {
                best[i] = Refined {
                    grasp: cur[i],
                    score: sg.scores[i],
                };
            }
            let dt = clip(
                Vector3::from(sg.translation[i]) * cfg.kappa_translation,
                cfg.max_translation_step,
            );
            let dw = clip(
                Vector3::from(sg.rotation[i]) * cfg.kappa_rotation,
                cfg.max_rotation_step,
            );
            let rotated = rotate_about_centre(&cur[i], &UnitQuaternion::from_scaled_axis(dw));
            let next = Grasp::new(rotated.rotation, rotated.position + dt);
            cur[i] = match cone {
                Some(c) => project_into_cone(&next, c),
                None => next,
            };
        }
    }
    Ok(best)
}
