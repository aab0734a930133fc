//! Evaluating many grasps: the analytic stage first, then physics for the grasps that
//! close on the object, in parallel over grasps with progress and cancellation.

use capgrasp_models::Grasp;
use capgrasp_models::task::{Cancelled, Task};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::analytic::{self, AnalyticResult, AnalyticVerdict, Contact, HandGeometry};
use crate::config::{EvalConfig, Stage};
use crate::error::SimError;
use crate::mesh::{Environment, ObjectMesh};
use crate::physics::{self, ObjectMotion, PhysicsResult, PhysicsVerdict};

/// The stage whose test decided a grasp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DecidedBy {
    Analytic,
    Physics,
    /// The input was unusable (non-finite grasp, invalid config).
    Input,
}

/// Why a grasp succeeded or failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The open gripper collides with the object or the environment.
    Collision,
    /// Closing met nothing between the pads.
    Empty,
    /// The contacts are not antipodal at the configured friction.
    NoForceClosure,
    /// Analytic success (analytic stage only).
    ForceClosure,
    /// Physics: a finger did not touch the object after closing.
    NoGrip,
    /// Physics: the object fell out or left the hand.
    Lost,
    /// Physics: the object stayed but slipped more than allowed.
    Slipped,
    /// Physics: the object is still between the fingers at the end.
    Held,
    /// The grasp or the config was unusable (see `error`).
    Invalid,
}

/// The result for one grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub success: bool,
    pub decided_by: DecidedBy,
    pub verdict: Verdict,
    /// The analytic stage's own success (force closure at the configured mu).
    pub analytic_success: bool,
    /// The physics stage's own success, where it ran.
    pub physics_success: Option<bool>,
    /// Pad contacts found by the analytic closing, object frame.
    pub contacts: Vec<Contact>,
    /// Distance between the pads when closed (physics if it ran, else analytic), m.
    pub closing_width: Option<f64>,
    pub min_mu: Option<f64>,
    pub min_mu_grid: Option<f64>,
    /// Robust friction margin of the analytic stage, [0, 1].
    pub quality: f64,
    /// How the object moved in the physics stage.
    pub object_motion: Option<ObjectMotion>,
    /// Simulated physics steps (0 when physics did not run).
    pub physics_steps: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl Outcome {
    fn invalid(reason: String) -> Self {
        Self {
            success: false,
            decided_by: DecidedBy::Input,
            verdict: Verdict::Invalid,
            analytic_success: false,
            physics_success: None,
            contacts: Vec::new(),
            closing_width: None,
            min_mu: None,
            min_mu_grid: None,
            quality: 0.0,
            object_motion: None,
            physics_steps: 0,
            error: Some(reason),
        }
    }

    pub fn collided(&self) -> bool {
        self.verdict == Verdict::Collision
    }
}

/// Errors of [`try_evaluate`].
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Invalid(#[from] SimError),
    #[error("cancelled")]
    Cancelled(#[from] Cancelled),
}

/// A per-grasp seed: independent of the thread that runs it (public so that
/// diagnostics reproduce `evaluate`'s analytic verdicts).
pub fn grasp_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn combine(cfg: &EvalConfig, a: AnalyticResult, p: Option<PhysicsResult>) -> Outcome {
    let analytic_success = a.passed();
    let analytic_verdict = match a.verdict {
        AnalyticVerdict::Collision { .. } => Verdict::Collision,
        AnalyticVerdict::Empty => Verdict::Empty,
        AnalyticVerdict::NoForceClosure => Verdict::NoForceClosure,
        AnalyticVerdict::Pass => Verdict::ForceClosure,
    };
    let mut out = Outcome {
        success: analytic_success,
        decided_by: DecidedBy::Analytic,
        verdict: analytic_verdict,
        analytic_success,
        physics_success: None,
        contacts: a.contacts,
        closing_width: a.closing_width,
        min_mu: a.min_mu,
        min_mu_grid: a.min_mu_grid,
        quality: a.quality,
        object_motion: None,
        physics_steps: 0,
        error: None,
    };
    if let Some(p) = p {
        out.physics_success = Some(p.held());
        out.closing_width = Some(p.closing_width);
        out.object_motion = Some(p.motion);
        out.physics_steps = p.steps;
        let gated = cfg.stage == Stage::Both && cfg.physics_needs_friction && !analytic_success;
        if !gated {
            out.success = p.held();
            out.decided_by = DecidedBy::Physics;
            out.verdict = match p.verdict {
                PhysicsVerdict::Held => Verdict::Held,
                PhysicsVerdict::NoGrip => Verdict::NoGrip,
                PhysicsVerdict::Lost => Verdict::Lost,
                PhysicsVerdict::Slipped => Verdict::Slipped,
            };
        }
    }
    out
}

/// Everything one grasp needs, shared across threads.
struct Context<'a> {
    object: &'a ObjectMesh,
    environment: Option<&'a Environment>,
    config: &'a EvalConfig,
    hand: HandGeometry,
}

impl Context<'_> {
    fn one(&self, index: usize, grasp: &Grasp) -> Outcome {
        if !grasp.is_finite() {
            return Outcome::invalid(format!("grasp {index} has non-finite numbers"));
        }
        let cfg = self.config;
        let iso = grasp.isometry();
        let a = analytic::analyze(
            self.object,
            self.environment,
            &self.hand,
            &cfg.analytic,
            &iso,
            grasp_seed(cfg.seed, index),
        );
        // Physics only for grasps that close on the object: collisions and empty
        // closings are decided analytically.
        let run_physics = match cfg.stage {
            Stage::Analytic => false,
            Stage::Physics => a.closes_on_object(),
            Stage::Both => a.closes_on_object() && (!cfg.physics_needs_friction || a.passed()),
        };
        let p = run_physics.then(|| {
            physics::simulate(
                self.object,
                self.environment,
                &cfg.gripper,
                &cfg.physics,
                &iso,
                false,
            )
        });
        combine(cfg, a, p)
    }
}

/// Evaluates `grasps` (gripper poses in the object frame) on `object`.
///
/// Progress and cancellation go through `task` (a checkpoint at least every ~0.5 s).
/// Outcomes are in the grasp order and are bit-identical for a config (seed included)
/// whatever the number of rayon threads. Unusable grasps, or an invalid config, give
/// outcomes with [`Verdict::Invalid`] and an `error` message; [`try_evaluate`] returns
/// a typed error instead.
pub fn evaluate(
    object: &ObjectMesh,
    grasps: &[Grasp],
    config: &EvalConfig,
    task: &dyn Task,
) -> Result<Vec<Outcome>, Cancelled> {
    evaluate_in(object, None, grasps, config, task)
}

/// [`evaluate`] with an environment (table, shelf) the gripper must not touch.
pub fn evaluate_in(
    object: &ObjectMesh,
    environment: Option<&Environment>,
    grasps: &[Grasp],
    config: &EvalConfig,
    task: &dyn Task,
) -> Result<Vec<Outcome>, Cancelled> {
    if let Err(e) = config.validate() {
        return Ok(grasps
            .iter()
            .map(|_| Outcome::invalid(e.to_string()))
            .collect());
    }
    let ctx = Context {
        object,
        environment,
        config,
        hand: HandGeometry::new(&config.gripper, &config.analytic),
    };
    if config.stage != Stage::Analytic && !grasps.is_empty() {
        task.checkpoint(0.0, "decomposing the object into convex pieces")?;
        let _ = object.convex_pieces_at(object.vhacd_resolution(config.physics.vhacd_voxel_size));
    }
    // Chunks sized to a fraction of a second of work, so checkpoints stay frequent.
    let chunk = if config.stage == Stage::Analytic {
        2048
    } else {
        32
    };
    let mut out = Vec::with_capacity(grasps.len());
    task.checkpoint(0.0, "evaluating grasps")?;
    for (c, block) in grasps.chunks(chunk).enumerate() {
        let base = c * chunk;
        let part: Vec<Outcome> = block
            .par_iter()
            .enumerate()
            .map(|(i, g)| ctx.one(base + i, g))
            .collect();
        out.extend(part);
        let done = out.len();
        task.checkpoint(
            done as f64 / grasps.len() as f64,
            &format!("{done}/{} grasps", grasps.len()),
        )?;
    }
    Ok(out)
}

/// [`evaluate_in`] that rejects an invalid config or grasp with a typed error.
pub fn try_evaluate(
    object: &ObjectMesh,
    environment: Option<&Environment>,
    grasps: &[Grasp],
    config: &EvalConfig,
    task: &dyn Task,
) -> Result<Vec<Outcome>, EvalError> {
    config.validate()?;
    if let Some(i) = grasps.iter().position(|g| !g.is_finite()) {
        return Err(SimError::InvalidGrasp {
            index: i,
            reason: "non-finite numbers".into(),
        }
        .into());
    }
    Ok(evaluate_in(object, environment, grasps, config, task)?)
}

/// Runs the physics protocol for one grasp and records its trajectory (for the viewer),
/// whatever the analytic stage says. The JSON of [`PhysicsResult`] is the replay.
pub fn replay(
    object: &ObjectMesh,
    environment: Option<&Environment>,
    grasp: &Grasp,
    config: &EvalConfig,
) -> Result<PhysicsResult, SimError> {
    config.validate()?;
    if !grasp.is_finite() {
        return Err(SimError::InvalidGrasp {
            index: 0,
            reason: "non-finite numbers".into(),
        });
    }
    Ok(physics::simulate(
        object,
        environment,
        &config.gripper,
        &config.physics,
        &grasp.isometry(),
        true,
    ))
}
