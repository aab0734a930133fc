//! Training the sampler (Algorithm 1) and the discriminator.
//!
//! Both trainers: AdamW with the learning rate annealed to 0 (cosine or linear over all
//! steps), seeded (the epoch's RNG is derived from the seed and the epoch number, so a
//! resumed run draws the same batches), a validation loss each epoch on held-out
//! objects, and a checkpoint after every epoch: `<net>.safetensors`, `<net>.json`
//! (`{"model", "training", ...}`), `<net>_state.json` (epochs done, loss history) and
//! `<net>_recipe.json` (the dataset's recipe and evaluator, and what else the run drew
//! on). Resuming restores the weights, the epoch and the schedule; the AdamW moment
//! estimates restart from zero (candle does not expose them).

mod common;
pub mod discriminator;
pub mod sampler;

pub use common::{EpochRecord, LrSchedule, TrainConfig, TrainReport};
pub use discriminator::{
    DiscriminatorTrainConfig, GraspLabeler, ProposalConfig, SampleMix, train_discriminator,
};
pub use sampler::{SamplerTrainConfig, train_sampler};
