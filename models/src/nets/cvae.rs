//! The CAPGrasp CVAE (paper Sec. IV-A): encoder q(z | T(O), T(g), alpha) and decoder
//! p(g | T(O), z, alpha), both PointNet++ with per-point features broadcast from a
//! per-sample vector. Everything lives in the approach space with the cloud centred.

use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use super::pointnet2::{BatchGrouping, PointNet2, PointNet2Config};
use crate::error::ModelError;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CvaeConfig {
    pub backbone: PointNet2Config,
    /// Latent size L (the paper uses 4).
    pub latent: usize,
}

impl CvaeConfig {
    pub fn small() -> Self {
        Self {
            backbone: PointNet2Config::small(),
            latent: 4,
        }
    }

    pub fn reference() -> Self {
        Self {
            backbone: PointNet2Config::reference(),
            latent: 4,
        }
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
        let b = &config.backbone;
        let encoder = PointNet2::new(b, GRASP_DIM + 1, false, vb.pp("encoder"))?;
        let decoder = PointNet2::new(b, config.latent + 1, false, vb.pp("decoder"))?;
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
    /// backbone's `global_scale`; `alpha`: (M, 1) in radians. Returns (mu, logvar).
    pub fn encode(
        &self,
        g: &BatchGrouping,
        positions: &Tensor,
        grasps: &Tensor,
        alpha: &Tensor,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let f = Tensor::cat(&[grasps, alpha], 1)?;
        let h = self.encoder.forward(g, positions, Some(&f))?;
        Ok((self.mu.forward(&h)?, self.logvar.forward(&h)?))
    }

    /// `z`: (M, L); `alpha`: (M, 1) in radians.
    pub fn decode(
        &self,
        g: &BatchGrouping,
        positions: &Tensor,
        z: &Tensor,
        alpha: &Tensor,
    ) -> candle_core::Result<Decoded> {
        let f = Tensor::cat(&[z, alpha], 1)?;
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
