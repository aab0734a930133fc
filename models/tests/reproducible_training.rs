//! The same config (seed included) and data give the same weights, bit for bit; another
//! seed gives other weights. Candle's own initialisation is unseeded, so this holds only
//! because fresh networks are built through `init::seeded_var_builder`.

mod common;

use capgrasp_models::task::Silent;
use capgrasp_models::train::{
    DiscriminatorTrainConfig, SamplerTrainConfig, TrainConfig, train_discriminator, train_sampler,
};
use common::*;

fn training(seed: u64) -> TrainConfig {
    TrainConfig {
        epochs: 1,
        batch_size: 4,
        samples_per_epoch: 8,
        validation_samples: 4,
        validation_fraction: 0.0,
        seed,
        ..Default::default()
    }
}

fn sampler_weights(seed: u64) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SamplerTrainConfig {
        model: tiny_cvae(),
        training: training(seed),
        beta: 1e-2,
        beta_warmup_epochs: 0.0,
    };
    train_sampler(&box_set(1), &cfg, dir.path(), false, &Silent).unwrap();
    std::fs::read(dir.path().join("sampler.safetensors")).unwrap()
}

fn discriminator_weights(seed: u64) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let cfg = DiscriminatorTrainConfig {
        model: tiny_discriminator(),
        training: training(seed),
        ..Default::default()
    };
    train_discriminator(&box_set(1), &cfg, None, dir.path(), false, &Silent).unwrap();
    std::fs::read(dir.path().join("discriminator.safetensors")).unwrap()
}

#[test]
fn a_seeded_training_run_is_reproducible() {
    assert_eq!(sampler_weights(5), sampler_weights(5));
    assert_ne!(sampler_weights(5), sampler_weights(6));
    assert_eq!(discriminator_weights(5), discriminator_weights(5));
    assert_ne!(discriminator_weights(5), discriminator_weights(6));
}
