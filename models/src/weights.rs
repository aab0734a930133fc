//! Weight directories: `sampler.safetensors` + `sampler.json` + `sampler_recipe.json`,
//! `discriminator.safetensors` + `discriminator.json` + `discriminator_recipe.json`.
//! Each config JSON holds `{"model": <config>, ...}`; anything else in it (training
//! config, figures) is informational. Each network has its own recipe (the data it was
//! trained on), since the two may be trained on different datasets.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device};
use candle_nn::VarMap;

use crate::init::seeded_var_builder;
use serde::de::DeserializeOwned;

use crate::error::ModelError;
use crate::nets::{Cvae, CvaeConfig, Discriminator, DiscriminatorConfig};

pub const SAMPLER_WEIGHTS: &str = "sampler.safetensors";
pub const SAMPLER_CONFIG: &str = "sampler.json";
pub const DISCRIMINATOR_WEIGHTS: &str = "discriminator.safetensors";
pub const DISCRIMINATOR_CONFIG: &str = "discriminator.json";
pub const SAMPLER_RECIPE: &str = "sampler_recipe.json";
pub const DISCRIMINATOR_RECIPE: &str = "discriminator_recipe.json";

/// `$CAPGRASP_WEIGHTS` if set, else the weights shipped in this crate's source tree.
pub fn default_weights_dir() -> PathBuf {
    match std::env::var_os("CAPGRASP_WEIGHTS") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/weights")),
    }
}

fn weights_error(path: &Path, detail: impl std::fmt::Display) -> ModelError {
    ModelError::Weights {
        path: path.display().to_string(),
        detail: detail.to_string(),
    }
}

/// The `model` entry of a config JSON.
pub fn read_model_config<T: DeserializeOwned>(path: &Path) -> Result<T, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|e| weights_error(path, e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| weights_error(path, e))?;
    let model = v
        .get("model")
        .ok_or_else(|| weights_error(path, "no \"model\" entry"))?;
    serde_json::from_value(model.clone()).map_err(|e| weights_error(path, e))
}

/// Load safetensors into the variables of a freshly built model, checking that every
/// variable is present with the right shape.
pub fn load_varmap(varmap: &mut VarMap, path: &Path) -> Result<(), ModelError> {
    if !path.is_file() {
        return Err(weights_error(path, "file not found"));
    }
    varmap.load(path).map_err(|e| weights_error(path, e))
}

pub fn save_varmap(varmap: &VarMap, path: &Path) -> Result<(), ModelError> {
    // Write then rename, so a crash never leaves a truncated checkpoint.
    let tmp = path.with_extension("safetensors.tmp");
    varmap.save(&tmp).map_err(|e| weights_error(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| ModelError::io(path, e))
}

/// A fresh CVAE with parameters drawn from seed 0 (see [`build_cvae_seeded`]).
pub fn build_cvae(config: &CvaeConfig, device: &Device) -> Result<(Cvae, VarMap), ModelError> {
    build_cvae_seeded(config, device, 0)
}

/// A fresh CVAE whose initial parameters depend only on `seed` (training uses its
/// config's seed, so a rerun starts from the same weights).
pub fn build_cvae_seeded(
    config: &CvaeConfig,
    device: &Device,
    seed: u64,
) -> Result<(Cvae, VarMap), ModelError> {
    let varmap = VarMap::new();
    let vb = seeded_var_builder(&varmap, seed, DType::F32, device);
    Ok((Cvae::new(config, vb)?, varmap))
}

/// A fresh discriminator with parameters drawn from seed 0.
pub fn build_discriminator(
    config: &DiscriminatorConfig,
    device: &Device,
) -> Result<(Discriminator, VarMap), ModelError> {
    build_discriminator_seeded(config, device, 0)
}

/// A fresh discriminator whose initial parameters depend only on `seed`.
pub fn build_discriminator_seeded(
    config: &DiscriminatorConfig,
    device: &Device,
    seed: u64,
) -> Result<(Discriminator, VarMap), ModelError> {
    let varmap = VarMap::new();
    let vb = seeded_var_builder(&varmap, seed, DType::F32, device);
    Ok((Discriminator::new(config, vb)?, varmap))
}

pub fn load_cvae(dir: &Path, device: &Device) -> Result<Cvae, ModelError> {
    let config: CvaeConfig = read_model_config(&dir.join(SAMPLER_CONFIG))?;
    let (net, mut vm) = build_cvae(&config, device)?;
    load_varmap(&mut vm, &dir.join(SAMPLER_WEIGHTS))?;
    Ok(net)
}

pub fn load_discriminator(dir: &Path, device: &Device) -> Result<Discriminator, ModelError> {
    let config: DiscriminatorConfig = read_model_config(&dir.join(DISCRIMINATOR_CONFIG))?;
    let (net, mut vm) = build_discriminator(&config, device)?;
    load_varmap(&mut vm, &dir.join(DISCRIMINATOR_WEIGHTS))?;
    Ok(net)
}

/// Write a JSON file atomically.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), ModelError> {
    let tmp = path.with_extension("json.tmp");
    let text =
        serde_json::to_string_pretty(value).map_err(|e| ModelError::BadInput(e.to_string()))?;
    std::fs::write(&tmp, text).map_err(|e| ModelError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| ModelError::io(path, e))
}
