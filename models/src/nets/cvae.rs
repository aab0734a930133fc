//! The CAPGrasp CVAE (paper Sec. IV-A): encoder q(z | T(O), T(g), alpha) and decoder
//! p(g | T(O), z, alpha), both PointNet++ with per-point features broadcast from a
//! per-sample vector. Everything lives in the approach space with the cloud centred.
//!
//! The same network serves the paper's learned baselines through [`Conditioning`]: with
//! no condition it is 6-DoF GraspNet's unconstrained CVAE (cloud frame, no approach
//! space), with a one-hot approach bin it is GoNet's discrete sampler (cloud frame).

use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use super::pointnet2::{BatchGrouping, PointNet2, PointNet2Config};
use crate::conditioning::ApproachBins;
use crate::error::ModelError;

/// What the CVAE is conditioned on, besides the cloud. JSON: `"alpha"` (the default,
/// also when the field is absent), `"none"`, or `{"bins": {"yaw": 8, "pitch": 4}}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Conditioning {
    /// CAPGrasp: the cone half-angle alpha (radians), one column; grasps and cloud in
    /// the approach space of the cone.
    #[default]
    Alpha,
    /// 6-DoF GraspNet: no condition; grasps and cloud in the centred cloud frame.
    #[serde(rename = "none")]
    Unconditioned,
    /// GoNet: a one-hot of the grasp approach's yaw/pitch bin in the cloud (camera)
    /// frame; grasps and cloud in the centred cloud frame.
    Bins(ApproachBins),
}

impl Conditioning {
    /// Columns of the condition tensor the encoder and decoder take.
    pub fn dim(&self) -> usize {
        match self {
            Self::Alpha => 1,
            Self::Unconditioned => 0,
            Self::Bins(b) => b.count(),
        }
    }

    pub fn is_alpha(&self) -> bool {
        matches!(self, Self::Alpha)
    }

    /// A short name for messages: `alpha`, `none`, `bins 8x4`.
    pub fn describe(&self) -> String {
        match self {
            Self::Alpha => "alpha".into(),
            Self::Unconditioned => "none".into(),
            Self::Bins(b) => format!("bins {}x{} (yaw x pitch)", b.yaw, b.pitch),
        }
    }
}

/// Missing fields take the small defaults (so a config may give only `condition`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CvaeConfig {
    pub backbone: PointNet2Config,
    /// Latent size L (the paper uses 4).
    pub latent: usize,
    /// Not written when `Alpha`, so CAPGrasp configs stay byte-identical to those
    /// written before the field existed (checkpoint resume compares them).
    #[serde(skip_serializing_if = "Conditioning::is_alpha")]
    pub condition: Conditioning,
}

impl Default for CvaeConfig {
    fn default() -> Self {
        Self::small()
    }
}

impl CvaeConfig {
    pub fn small() -> Self {
        Self {
            backbone: PointNet2Config::small(),
            latent: 4,
            condition: Conditioning::Alpha,
        }
    }

    pub fn reference() -> Self {
        Self {
            backbone: PointNet2Config::reference(),
            latent: 4,
            condition: Conditioning::Alpha,
        }
    }

    /// Columns of the condition tensor (1 for alpha, 0 unconditioned, yaw x pitch bins).
    pub fn condition_dim(&self) -> usize {
        self.condition.dim()
    }
}

/// Grasp input width of the encoder: quaternion (4) + translation (3).
pub const GRASP_DIM: usize = 7;

#[derive(Clone, Debug)]
pub struct Cvae {
    config: CvaeConfig,
    encoder: PointNet2,
    mu: Linear,
    logvar: Linear,
    decoder: PointNet2,
    quaternion: Linear,
    translation: Linear,
}

/// A decoded batch: unit quaternions (M, 4) as [w, x, y, z] and translations (M, 3) in
/// metres, relative to the cloud centroid, in the approach space.
pub struct Decoded {
    pub quaternion: Tensor,
    pub translation: Tensor,
}

impl Cvae {
    pub fn new(config: &CvaeConfig, vb: VarBuilder) -> Result<Self, ModelError> {
        if config.latent == 0 {
            return Err(ModelError::BadConfig("latent size must be positive".into()));
        }
        if let Conditioning::Bins(bins) = &config.condition {
            bins.validate()?;
        }
        let b = &config.backbone;
        let c = config.condition_dim();
        let encoder = PointNet2::new(b, GRASP_DIM + c, false, vb.pp("encoder"))?;
        let decoder = PointNet2::new(b, config.latent + c, false, vb.pp("decoder"))?;
        let f = b.out_dim();
        Ok(Self {
            config: config.clone(),
            mu: candle_nn::linear(f, config.latent, vb.pp("mu"))?,
            logvar: candle_nn::linear(f, config.latent, vb.pp("logvar"))?,
            quaternion: candle_nn::linear(f, 4, vb.pp("quaternion"))?,
            translation: candle_nn::linear(f, 3, vb.pp("translation"))?,
            encoder,
            decoder,
        })
    }

    pub fn config(&self) -> &CvaeConfig {
        &self.config
    }

    /// `grasps`: (M, 7) = [w, x, y, z, px, py, pz] with positions divided by the
    /// backbone's `global_scale`; `condition`: (M, condition_dim) (alpha in radians for
    /// CAPGrasp, see [`Cvae::condition_tensor`]). Returns (mu, logvar).
    pub fn encode(
        &self,
        g: &BatchGrouping,
        positions: &Tensor,
        grasps: &Tensor,
        condition: &Tensor,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let f = self.with_condition(grasps, condition)?;
        let h = self.encoder.forward(g, positions, Some(&f))?;
        Ok((self.mu.forward(&h)?, self.logvar.forward(&h)?))
    }

    /// `z`: (M, L); `condition`: (M, condition_dim).
    pub fn decode(
        &self,
        g: &BatchGrouping,
        positions: &Tensor,
        z: &Tensor,
        condition: &Tensor,
    ) -> candle_core::Result<Decoded> {
        let f = self.with_condition(z, condition)?;
        let h = self.decoder.forward(g, positions, Some(&f))?;
        let q = self.quaternion.forward(&h)?;
        let norm = (q.sqr()?.sum_keepdim(1)? + 1e-12)?.sqrt()?;
        let scale = self.config.backbone.global_scale as f64;
        Ok(Decoded {
            quaternion: q.broadcast_div(&norm)?,
            translation: (self.translation.forward(&h)? * scale)?,
        })
    }
}

impl Cvae {
    /// The per-sample features: `x` with the condition columns appended (none when
    /// unconditioned). Checks the condition's width so a mismatch is an error, not a
    /// silently wrong network input.
    fn with_condition(&self, x: &Tensor, condition: &Tensor) -> candle_core::Result<Tensor> {
        let (m, c) = condition.dims2()?;
        let want = self.config.condition_dim();
        if c != want || m != x.dim(0)? {
            candle_core::bail!(
                "condition tensor is ({m}, {c}), expected ({}, {want}) for conditioning {}",
                x.dim(0)?,
                self.config.condition.describe()
            );
        }
        if want == 0 {
            return Ok(x.clone());
        }
        Tensor::cat(&[x, condition], 1)
    }

    /// The (M, condition_dim) tensor of `rows`, each `condition_dim` long (alpha in
    /// radians, nothing, or a one-hot bin: see [`crate::conditioning::condition_row`]).
    pub fn condition_tensor(
        &self,
        rows: &[Vec<f32>],
        device: &candle_core::Device,
    ) -> Result<Tensor, ModelError> {
        let c = self.config.condition_dim();
        if let Some(bad) = rows.iter().find(|r| r.len() != c) {
            return Err(ModelError::BadInput(format!(
                "a condition row has {} columns, the network takes {c} ({})",
                bad.len(),
                self.config.condition.describe()
            )));
        }
        let flat: Vec<f32> = rows.iter().flatten().copied().collect();
        Ok(Tensor::from_vec(flat, (rows.len(), c), device)?)
    }
}
