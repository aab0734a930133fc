//! The grasp discriminator D_psi(S=1 | g, O) (paper Sec. IV-C, as in 6-DoF GraspNet):
//! the object cloud plus the 6 control points of g, told apart by a binary feature,
//! through PointNet++ to one logit.

use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use super::pointnet2::{BatchGrouping, PointNet2, PointNet2Config};
use crate::error::ModelError;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiscriminatorConfig {
    pub backbone: PointNet2Config,
}

impl DiscriminatorConfig {
    pub fn small() -> Self {
        Self {
            backbone: PointNet2Config::small(),
        }
    }

    pub fn reference() -> Self {
        Self {
            backbone: PointNet2Config::reference(),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Discriminator {
    config: DiscriminatorConfig,
    backbone: PointNet2,
    head: Linear,
}

impl Discriminator {
    pub fn new(config: &DiscriminatorConfig, vb: VarBuilder) -> Result<Self, ModelError> {
        let backbone = PointNet2::new(&config.backbone, 0, true, vb.pp("backbone"))?;
        Ok(Self {
            config: config.clone(),
            head: candle_nn::linear(config.backbone.out_dim(), 1, vb.pp("head"))?,
            backbone,
        })
    }

    pub fn config(&self) -> &DiscriminatorConfig {
        &self.config
    }

    /// `positions`: (M, 6 + N, 3), the control points first (see
    /// [`BatchGrouping::positions`]). Returns (M,) logits.
    pub fn forward(&self, g: &BatchGrouping, positions: &Tensor) -> candle_core::Result<Tensor> {
        let h = self.backbone.forward(g, positions, None)?;
        self.head.forward(&h)?.squeeze(1)
    }
}
