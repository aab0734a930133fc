//! The CAPGrasp networks on candle: a PointNet++ backbone, the CVAE sampler
//! Q_theta(G | O, alpha) and the discriminator D_psi(S=1 | g, O).

pub mod cvae;
pub mod discriminator;
pub mod pointnet2;

pub use cvae::{Cvae, CvaeConfig};
pub use discriminator::{Discriminator, DiscriminatorConfig};
pub use pointnet2::{
    BatchGrouping, GroupingSample, ObjectGrouping, PointNet2, PointNet2Config, SetAbstractionConfig,
};
