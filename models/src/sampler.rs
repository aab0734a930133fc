//! The CAPGrasp sampler: cloud + cone in, scored grasps in the cloud's frame out.
//!
//! centre the cloud -> resample (FPS) -> rotate into the approach space of the cone
//! (Eq. 2-3) -> decode n latent draws in one batched forward -> score with the
//! discriminator -> optional refinement -> rotate back and un-centre.
//!
//! With [`Sampler::feasibility`] enabled (the default for loaded CAPGrasp weights),
//! refinement's target and the ranking score are D x f(g | cloud), the cloud-based
//! feasibility term of [`crate::feasibility`] (an extension beyond the paper).
//!
//! The baselines' CVAEs (see [`crate::nets::cvae::Conditioning`]) decode in the centred
//! cloud frame instead ([`Sampler::sample_unconditioned`], [`Sampler::sample_in_bins`]);
//! [`Sampler::score_in_cone`] then scores and refines their grasps with the same
//! discriminator, in the same frame, as CAPGrasp's own.

use std::path::Path;
use std::time::Instant;

use candle_core::{Device, Tensor};
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::conditioning::{PreparedCloud, grasps_from_tensors};
use crate::error::ModelError;
use crate::feasibility::{CloudFeasibility, FeasibilityConfig};
use crate::geometry::{ApproachSpace, Cone, Grasp};
use crate::nets::cvae::Conditioning;
use crate::nets::{BatchGrouping, Cvae, Discriminator, GroupingSample};
use crate::refine::{
    GraspScorer, RefineConfig, ScoreSmoothing, gradient_ascent, metropolis_hastings_with,
    project_into_cone, smoothed_scores,
};
use crate::task::Task;
use crate::weights;

/// Most grasps one request may ask for.
pub const MAX_GRASPS: usize = 5000;
/// Decoder batch: bounds the memory of one forward pass.
const CHUNK: usize = 256;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RefineMode {
    None,
    Unconstrained,
    Constrained,
    Gradient,
}

impl std::str::FromStr for RefineMode {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "none" => Ok(Self::None),
            "unconstrained" => Ok(Self::Unconstrained),
            "constrained" => Ok(Self::Constrained),
            "gradient" => Ok(Self::Gradient),
            _ => Err(ModelError::BadInput(format!(
                "unknown refinement {s:?}: use none, unconstrained, constrained or gradient"
            ))),
        }
    }
}

/// A generated grasp in the frame of the input cloud.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ScoredGrasp {
    #[serde(flatten)]
    pub grasp: Grasp,
    /// The score grasps are ranked by: the discriminator's (smoothed) success
    /// probability, times the feasibility when that term is on.
    pub score: f32,
    /// The discriminator's (smoothed) success probability alone, for methods ranked by
    /// the discriminator.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub discriminator: Option<f32>,
    /// f(g | cloud) of the feasibility term, when it is on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feasibility: Option<f32>,
    pub in_cone: bool,
    /// Angle between the approach and the cone axis, degrees.
    pub cone_angle_deg: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct SampleOutput {
    /// Sorted by score, best first.
    pub grasps: Vec<ScoredGrasp>,
    /// Fraction of grasps whose approach lies in the cone.
    pub kept_ratio: f64,
    pub elapsed_ms: f64,
}

pub struct Sampler {
    cvae: Cvae,
    discriminator: Discriminator,
    device: Device,
    pub refine: RefineConfig,
    /// How the returned grasps are scored (and so ranked), after any refinement.
    pub smoothing: ScoreSmoothing,
    /// The cloud-based feasibility term in refinement's target and the ranking. Off for
    /// networks built in memory and for [`Sampler::load_split`] (the baselines'
    /// pairing, and the trainer's refiner); on for [`Sampler::load`] unless the weights
    /// folder's [`FEASIBILITY_CONFIG`] says otherwise.
    pub feasibility: FeasibilityConfig,
    /// The largest alpha seen in training (radians); wider cones condition on it.
    pub alpha_max: f64,
    /// Which weights these are: the first 12 hex digits of the SHA-256 of the CVAE's and
    /// the discriminator's safetensors files, so stored results name their weights.
    /// Empty for networks built in memory.
    pub fingerprint: String,
}

/// Optional file in a weights folder: the [`FeasibilityConfig`] that [`Sampler::load`]
/// uses instead of the default (e.g. `{"enabled": false}` for the paper's sampler).
pub const FEASIBILITY_CONFIG: &str = "feasibility.json";

/// First 12 hex digits of the SHA-256 over the files' bytes, in order.
pub(crate) fn fingerprint_of(files: &[std::path::PathBuf]) -> Result<String, ModelError> {
    use sha2::{Digest, Sha256};
    let mut hasher = Sha256::new();
    for f in files {
        hasher.update(std::fs::read(f).map_err(|e| ModelError::io(f, e))?);
    }
    Ok(hasher
        .finalize()
        .iter()
        .take(6)
        .map(|b| format!("{b:02x}"))
        .collect())
}

impl Sampler {
    pub fn new(cvae: Cvae, discriminator: Discriminator, device: Device) -> Self {
        Self {
            cvae,
            discriminator,
            device,
            refine: RefineConfig::default(),
            smoothing: ScoreSmoothing::default(),
            feasibility: FeasibilityConfig::disabled(),
            alpha_max: std::f64::consts::FRAC_PI_2,
            fingerprint: String::new(),
        }
    }

    /// Load both networks from a weights directory (see [`crate::weights`]).
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let device = Device::Cpu;
        let cvae = weights::load_cvae(dir, &device)?;
        let disc = weights::load_discriminator(dir, &device)?;
        let mut s = Self::new(cvae, disc, device);
        s.fingerprint = fingerprint_of(&[
            dir.join(weights::SAMPLER_WEIGHTS),
            dir.join(weights::DISCRIMINATOR_WEIGHTS),
        ])?;
        if let Ok(text) = std::fs::read_to_string(dir.join(weights::SAMPLER_CONFIG))
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
            && let Some(a) = v
                .pointer("/training/alpha_max_deg")
                .and_then(|a| a.as_f64())
        {
            s.alpha_max = a.to_radians();
        }
        s.feasibility = read_feasibility(dir)?;
        Ok(s)
    }

    pub fn cvae(&self) -> &Cvae {
        &self.cvae
    }

    pub fn discriminator(&self) -> &Discriminator {
        &self.discriminator
    }

    /// Sample `n` grasps on `cloud` (any frame, metres) whose approach should lie in `cone`
    /// (same frame). Deterministic for a given seed.
    pub fn sample(
        &self,
        cloud: &[Point3<f32>],
        cone: &Cone,
        n: usize,
        refine: RefineMode,
        seed: u64,
        task: &dyn Task,
    ) -> Result<SampleOutput, ModelError> {
        let start = Instant::now();
        if n == 0 || n > MAX_GRASPS {
            return Err(ModelError::BadInput(format!(
                "the number of grasps must be in 1..={MAX_GRASPS}, got {n}"
            )));
        }
        self.require(Conditioning::Alpha)?;
        task.checkpoint(0.0, "preparing the cloud")?;
        let space = ApproachSpace::for_cone(cone);
        let gen_cloud = PreparedCloud::new(&self.cvae.config().backbone, cloud)?;
        let disc_cfg = &self.discriminator.config().backbone;
        let disc_cloud = if *disc_cfg == self.cvae.config().backbone {
            gen_cloud.clone()
        } else {
            PreparedCloud::new(disc_cfg, cloud)?
        };
        let approach = self.generate(&gen_cloud, &space, cone.half_angle(), n, seed, task)?;
        self.score_and_refine(
            &disc_cloud,
            &space,
            cone,
            approach,
            refine,
            seed,
            start,
            task,
        )
    }

    /// Score (and refine, with `refine`) grasps that are in the centred approach space of
    /// `cone`, then move them back to the input frame: the second half of every entry
    /// point, so all methods share the same discriminator and refinement.
    #[allow(clippy::too_many_arguments)]
    fn score_and_refine(
        &self,
        disc_cloud: &PreparedCloud,
        space: &ApproachSpace,
        cone: &Cone,
        approach: Vec<Grasp>,
        refine: RefineMode,
        seed: u64,
        start: Instant,
        task: &dyn Task,
    ) -> Result<SampleOutput, ModelError> {
        let space = *space;
        task.checkpoint(0.5, "scoring")?;
        let disc_points = disc_cloud.in_approach_space(&space);
        let scorer = GraspScorer {
            discriminator: &self.discriminator,
            cloud: &disc_points,
            grouping: &disc_cloud.grouping,
            device: &self.device,
        };
        // The same cone in the approach space: axis -y.
        let cone_a = Cone::new(-Vector3::y(), cone.half_angle())?;
        let sub = SubTask {
            task,
            from: 0.5,
            to: 0.95,
        };
        let feasibility = self.feasibility_term()?;
        let feasibility = feasibility.as_ref();
        // The ranking score of grasps: smoothed D, times f(g | cloud) when the term is on
        // (f at the grasp itself: the geometry needs no smoothing).
        let ranked = |grasps: &[Grasp], salt: u64| -> Result<Ranked, ModelError> {
            let d = smoothed_scores(&scorer, grasps, &self.smoothing, seed ^ salt, CHUNK)?;
            Ok(Ranked::new(
                d,
                feasibility.map(|f| f.scores(grasps, &disc_points)),
            ))
        };
        // Every method's grasps are ranked by the same score, refined or not.
        let (refined, ranking): (Vec<Grasp>, Ranked) = match refine {
            RefineMode::None => {
                let r = ranked(&approach, 0x5c0e)?;
                (approach, r)
            }
            RefineMode::Unconstrained | RefineMode::Constrained | RefineMode::Gradient => {
                let c = (refine != RefineMode::Unconstrained).then_some(&cone_a);
                // MH's target is D x f inside the cone when the term is on; gradient
                // ascent follows D alone and the term enters when the best is kept.
                let chains = if refine == RefineMode::Gradient {
                    gradient_ascent(&scorer, &approach, c, &self.refine, &sub)?
                } else {
                    metropolis_hastings_with(
                        &scorer,
                        feasibility,
                        &approach,
                        c,
                        &self.refine,
                        seed ^ 0x5eed,
                        &sub,
                    )?
                };
                let ends: Vec<Grasp> = chains.into_iter().map(|r| r.grasp).collect();
                // "Keep the best", judged by the ranking score: the chain picked its best
                // state by single evaluations of D, whose errors its search seeks out, so
                // a start (moved into the cone where the chain was) that scores higher
                // under the smoothed score is kept instead.
                let starts: Vec<Grasp> = match c {
                    Some(cone) => approach
                        .iter()
                        .map(|g| project_into_cone(g, cone))
                        .collect(),
                    None => approach,
                };
                // The same jitter for both (common random numbers): an unmoved grasp ties and a
                // moved one is compared on equal terms.
                let (end_s, start_s) = (ranked(&ends, 0x5c0e)?, ranked(&starts, 0x5c0e)?);
                let kept: Vec<Grasp> = ends
                    .into_iter()
                    .zip(end_s.score)
                    .zip(starts.into_iter().zip(start_s.score))
                    .map(|(end, start)| if end.1 >= start.1 { end.0 } else { start.0 })
                    .collect();
                // Ranked by a fresh jitter: the one that chose is biased towards its own
                // errors (the larger of two noisy numbers).
                let r = ranked(&kept, 0x5c10)?;
                (kept, r)
            }
        };
        let mut grasps: Vec<ScoredGrasp> = refined
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let g = disc_cloud.grasp_from_approach(&space, g);
                let v = g.approach();
                ScoredGrasp {
                    grasp: g,
                    score: ranking.score[i],
                    discriminator: Some(ranking.discriminator[i]),
                    feasibility: ranking.feasibility.as_ref().map(|f| f[i]),
                    in_cone: cone.contains(&v),
                    cone_angle_deg: cone.angle_to(&v).to_degrees(),
                }
            })
            .collect();
        grasps.sort_by(|a, b| b.score.total_cmp(&a.score));
        let kept = grasps.iter().filter(|g| g.in_cone).count();
        task.checkpoint(1.0, "done")?;
        Ok(SampleOutput {
            kept_ratio: kept as f64 / grasps.len() as f64,
            grasps,
            elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// Decode `n` grasps in the (centred) approach space (CAPGrasp weights only).
    pub fn generate(
        &self,
        cloud: &PreparedCloud,
        space: &ApproachSpace,
        alpha: f64,
        n: usize,
        seed: u64,
        task: &dyn Task,
    ) -> Result<Vec<Grasp>, ModelError> {
        self.require(Conditioning::Alpha)?;
        let points = cloud.in_approach_space(space);
        let alpha = alpha.min(self.alpha_max);
        let rows = vec![vec![alpha as f32]; n];
        decode_rows(&self.cvae, &self.device, cloud, &points, &rows, seed, task)
    }

    /// The CVAE's conditioning (from the weights' config).
    pub fn conditioning(&self) -> Conditioning {
        self.cvae.config().condition
    }

    /// Load a sampler whose CVAE is in `sampler_dir` and whose discriminator is in
    /// `discriminator_dir` (the baselines reuse CAPGrasp's discriminator).
    pub fn load_split(sampler_dir: &Path, discriminator_dir: &Path) -> Result<Self, ModelError> {
        let device = Device::Cpu;
        let cvae = weights::load_cvae(sampler_dir, &device)?;
        let disc = weights::load_discriminator(discriminator_dir, &device)?;
        let mut s = Self::new(cvae, disc, device);
        s.fingerprint = fingerprint_of(&[
            sampler_dir.join(weights::SAMPLER_WEIGHTS),
            discriminator_dir.join(weights::DISCRIMINATOR_WEIGHTS),
        ])?;
        Ok(s)
    }

    fn require(&self, want: Conditioning) -> Result<(), ModelError> {
        let have = self.conditioning();
        let same = std::mem::discriminant(&have) == std::mem::discriminant(&want);
        if !same {
            return Err(ModelError::BadInput(format!(
                "these sampler weights are conditioned on {}, not {}",
                have.describe(),
                want.describe()
            )));
        }
        Ok(())
    }

    /// Unconditioned CVAE (6-DoF GraspNet style): `n` grasps in the frame of `cloud`,
    /// deterministic for a seed. Unscored; see [`Sampler::score_in_cone`].
    pub fn sample_unconditioned(
        &self,
        cloud: &[Point3<f32>],
        n: usize,
        seed: u64,
        task: &dyn Task,
    ) -> Result<Vec<Grasp>, ModelError> {
        self.require(Conditioning::Unconditioned)?;
        check_count(n)?;
        self.decode_in_cloud_frame(cloud, &vec![Vec::new(); n], seed, task)
    }

    /// Binned CVAE (GoNet style): `count` grasps conditioned on each `(bin, count)`, in
    /// the frame of `cloud` (the frame the bins are defined in), in the order given.
    pub fn sample_in_bins(
        &self,
        cloud: &[Point3<f32>],
        bins: &[(usize, usize)],
        seed: u64,
        task: &dyn Task,
    ) -> Result<Vec<Grasp>, ModelError> {
        let Conditioning::Bins(layout) = self.conditioning() else {
            return Err(ModelError::BadInput(format!(
                "these sampler weights are conditioned on {}, not on approach bins",
                self.conditioning().describe()
            )));
        };
        if let Some((b, _)) = bins.iter().find(|(b, _)| *b >= layout.count()) {
            return Err(ModelError::BadInput(format!(
                "bin {b} does not exist: the weights have {} bins",
                layout.count()
            )));
        }
        let n: usize = bins.iter().map(|(_, k)| k).sum();
        check_count(n)?;
        let rows: Vec<Vec<f32>> = bins
            .iter()
            .flat_map(|&(b, k)| std::iter::repeat_n(layout.one_hot(b), k))
            .collect();
        self.decode_in_cloud_frame(cloud, &rows, seed, task)
    }

    /// One grasp per conditioning row for samplers that work in the cloud's own frame
    /// (centred on its centroid, no approach-space transform): decoded, then moved
    /// back into the frame of `cloud`.
    fn decode_in_cloud_frame(
        &self,
        cloud: &[Point3<f32>],
        rows: &[Vec<f32>],
        seed: u64,
        task: &dyn Task,
    ) -> Result<Vec<Grasp>, ModelError> {
        task.checkpoint(0.0, "preparing the cloud")?;
        let prepared = PreparedCloud::new(&self.cvae.config().backbone, cloud)?;
        let grasps = decode_rows(
            &self.cvae,
            &self.device,
            &prepared,
            &prepared.points,
            rows,
            seed,
            task,
        )?;
        Ok(grasps.iter().map(|g| prepared.uncentre_grasp(g)).collect())
    }

    /// Score grasps given in the frame of `cloud` with the discriminator, exactly as
    /// [`Sampler::sample`] scores its own (in the approach space of `cone`), with
    /// optional refinement (`Unconstrained` lets grasps leave the cone). Sorted best
    /// first; `kept_ratio` is the in-cone fraction after refinement.
    pub fn score_in_cone(
        &self,
        cloud: &[Point3<f32>],
        cone: &Cone,
        grasps: &[Grasp],
        refine: RefineMode,
        seed: u64,
        task: &dyn Task,
    ) -> Result<SampleOutput, ModelError> {
        let start = Instant::now();
        check_count(grasps.len())?;
        let (space, disc_cloud, approach) = self.to_approach_space(cloud, cone, grasps)?;
        self.score_and_refine(
            &disc_cloud,
            &space,
            cone,
            approach,
            refine,
            seed,
            start,
            task,
        )
    }

    /// Discriminator success probabilities of `grasps` (in the frame of `cloud`), in
    /// input order, judged in the approach space of `cone` as [`Sampler::sample`] judges
    /// its own: for measuring the discriminator on labelled grasps.
    pub fn scores_in_cone(
        &self,
        cloud: &[Point3<f32>],
        cone: &Cone,
        grasps: &[Grasp],
    ) -> Result<Vec<f32>, ModelError> {
        self.scores_in_cone_with(cloud, cone, grasps, &ScoreSmoothing::none(), false, 0)
    }

    /// [`Sampler::scores_in_cone`] through [`Sampler::smoothing`] and, when it is on,
    /// times the feasibility term: the scores grasps are ranked by when sampled or
    /// refined, for measuring that ranking.
    pub fn ranking_scores_in_cone(
        &self,
        cloud: &[Point3<f32>],
        cone: &Cone,
        grasps: &[Grasp],
        seed: u64,
    ) -> Result<Vec<f32>, ModelError> {
        self.smoothing.validate()?;
        self.scores_in_cone_with(cloud, cone, grasps, &self.smoothing, true, seed)
    }

    fn scores_in_cone_with(
        &self,
        cloud: &[Point3<f32>],
        cone: &Cone,
        grasps: &[Grasp],
        smoothing: &ScoreSmoothing,
        with_feasibility: bool,
        seed: u64,
    ) -> Result<Vec<f32>, ModelError> {
        let (space, disc_cloud, approach) = self.to_approach_space(cloud, cone, grasps)?;
        let disc_points = disc_cloud.in_approach_space(&space);
        let scorer = GraspScorer {
            discriminator: &self.discriminator,
            cloud: &disc_points,
            grouping: &disc_cloud.grouping,
            device: &self.device,
        };
        let d = smoothed_scores(&scorer, &approach, smoothing, seed ^ 0x5c0e, CHUNK)?;
        let feasibility = match with_feasibility {
            true => self.feasibility_term()?,
            false => None,
        };
        Ok(match feasibility {
            Some(f) => Ranked::new(d, Some(f.scores(&approach, &disc_points))).score,
            None => d,
        })
    }

    /// The feasibility term of [`Sampler::feasibility`], `None` when it is off.
    pub fn feasibility_term(&self) -> Result<Option<CloudFeasibility>, ModelError> {
        if !self.feasibility.enabled {
            return Ok(None);
        }
        CloudFeasibility::franka_panda(&self.feasibility).map(Some)
    }

    /// Caller-frame grasps on `cloud` as the discriminator sees them: the cone's approach
    /// space, the cloud prepared (and centred) for the discriminator's backbone.
    fn to_approach_space(
        &self,
        cloud: &[Point3<f32>],
        cone: &Cone,
        grasps: &[Grasp],
    ) -> Result<(ApproachSpace, PreparedCloud, Vec<Grasp>), ModelError> {
        if let Some(i) = grasps.iter().position(|g| !g.is_finite()) {
            return Err(ModelError::BadInput(format!("grasp {i} is not finite")));
        }
        let space = ApproachSpace::for_cone(cone);
        let disc_cloud = PreparedCloud::new(&self.discriminator.config().backbone, cloud)?;
        let approach = grasps
            .iter()
            .map(|g| disc_cloud.grasp_to_approach(&space, g))
            .collect();
        Ok((space, disc_cloud, approach))
    }
}

/// Ranking scores of a batch of grasps: the discriminator's, the feasibility (when on)
/// and their product, the score.
struct Ranked {
    discriminator: Vec<f32>,
    feasibility: Option<Vec<f32>>,
    score: Vec<f32>,
}

impl Ranked {
    fn new(discriminator: Vec<f32>, feasibility: Option<Vec<f32>>) -> Self {
        let score = match &feasibility {
            Some(f) => discriminator.iter().zip(f).map(|(d, f)| d * f).collect(),
            None => discriminator.clone(),
        };
        Self {
            discriminator,
            feasibility,
            score,
        }
    }
}

/// The feasibility config of a weights folder: its [`FEASIBILITY_CONFIG`], else the
/// default (on).
fn read_feasibility(dir: &Path) -> Result<FeasibilityConfig, ModelError> {
    let path = dir.join(FEASIBILITY_CONFIG);
    let config = match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str::<FeasibilityConfig>(&text)
            .map_err(|e| ModelError::BadConfig(format!("{}: {e}", path.display())))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => FeasibilityConfig::default(),
        Err(e) => return Err(ModelError::io(&path, e)),
    };
    config.validate()?;
    Ok(config)
}

/// Decode one grasp per condition row with `cvae` on the centred `points` (grouped as
/// `cloud`), in chunks; z ~ N(0, I) drawn from one seeded stream.
pub(crate) fn decode_rows(
    cvae: &Cvae,
    device: &Device,
    cloud: &PreparedCloud,
    points: &[Point3<f32>],
    rows: &[Vec<f32>],
    seed: u64,
    task: &dyn Task,
) -> Result<Vec<Grasp>, ModelError> {
    let n = rows.len();
    let latent = cvae.config().latent;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    let mut done = 0;
    while done < n {
        let m = CHUNK.min(n - done);
        task.checkpoint(0.5 * done as f64 / n as f64, "decoding grasps")?;
        let samples: Vec<GroupingSample<'_>> = (0..m)
            .map(|_| GroupingSample {
                grouping: &cloud.grouping,
                cloud: points,
                prefix: &[],
            })
            .collect();
        // Sampling needs no gradients: the fused backbone path.
        let g = BatchGrouping::new(&cvae.config().backbone, &samples, device)?.for_inference();
        let np = points.len();
        let clouds = BatchGrouping::clouds_tensor(&[points], device)?
            .broadcast_as((m, np, 3))?
            .contiguous()?;
        let z: Vec<f32> = (0..m * latent)
            .map(|_| StandardNormal.sample(&mut rng))
            .collect();
        let z = Tensor::from_vec(z, (m, latent), device)?;
        let c = cvae.condition_tensor(&rows[done..done + m], device)?;
        let d = cvae.decode(&g, &g.positions(None, &clouds)?, &z, &c)?;
        out.extend(grasps_from_tensors(&d.quaternion, &d.translation)?);
        done += m;
    }
    Ok(out)
}

/// `n` unscored grasps from a CAPGrasp (alpha-conditioned) `cvae` for `cloud` in `cone`
/// (same frame), in that frame: what [`Sampler::sample`] decodes before scoring. The
/// discriminator trainer uses it to label the sampler's own proposals.
pub fn propose_in_cone(
    cvae: &Cvae,
    cloud: &[Point3<f32>],
    cone: &Cone,
    n: usize,
    seed: u64,
) -> Result<Vec<Grasp>, ModelError> {
    if !matches!(cvae.config().condition, Conditioning::Alpha) {
        return Err(ModelError::BadInput(format!(
            "proposals need CAPGrasp weights conditioned on alpha, not {}",
            cvae.config().condition.describe()
        )));
    }
    check_count(n)?;
    let device = Device::Cpu;
    let space = ApproachSpace::for_cone(cone);
    let prepared = PreparedCloud::new(&cvae.config().backbone, cloud)?;
    let points = prepared.in_approach_space(&space);
    let rows = vec![vec![cone.half_angle() as f32]; n];
    let grasps = decode_rows(
        cvae,
        &device,
        &prepared,
        &points,
        &rows,
        seed,
        &crate::task::Silent,
    )?;
    Ok(grasps
        .iter()
        .map(|g| prepared.grasp_from_approach(&space, g))
        .collect())
}

fn check_count(n: usize) -> Result<(), ModelError> {
    if n == 0 || n > MAX_GRASPS {
        return Err(ModelError::BadInput(format!(
            "the number of grasps must be in 1..={MAX_GRASPS}, got {n}"
        )));
    }
    Ok(())
}

/// Maps a sub-computation's progress into a slice of the parent's.
struct SubTask<'a> {
    task: &'a dyn Task,
    from: f64,
    to: f64,
}

impl Task for SubTask<'_> {
    fn progress(&self, fraction: f64, message: &str) {
        self.task.progress(
            self.from + (self.to - self.from) * fraction.clamp(0.0, 1.0),
            message,
        );
    }
    fn is_cancelled(&self) -> bool {
        self.task.is_cancelled()
    }
}
