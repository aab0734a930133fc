//! Seeded parameter initialisation.
//!
//! candle-nn's layer constructors initialise fresh parameters from the CPU device's
//! unseeded thread RNG (huggingface/candle#2651), so two training runs with the same
//! seed would start from different weights. [`seeded_var_builder`] keeps candle's
//! initialisers (the `Init` each constructor asks for: Kaiming, uniform, constant) but
//! draws them from a ChaCha stream per parameter, keyed by the run's seed and the
//! parameter's name, so the start does not depend on construction order or threads.

use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::init::{Init, NormalOrUniform};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A [`VarBuilder`] that creates missing variables in `varmap` (as
/// `VarBuilder::from_varmap` does) with values drawn from `seed`.
pub fn seeded_var_builder(
    varmap: &VarMap,
    seed: u64,
    dtype: DType,
    device: &Device,
) -> VarBuilder<'static> {
    let backend: Box<dyn SimpleBackend> = Box::new(SeededVarMap {
        varmap: varmap.clone(),
        seed,
    });
    VarBuilder::from_backend(backend, dtype, device.clone())
}

struct SeededVarMap {
    varmap: VarMap,
    seed: u64,
}

/// FNV-1a: a stable per-name key (std's hasher is not stable across releases).
fn name_key(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// `count` values from `init`, as candle's `Init::var` would draw them.
fn draw(init: Init, shape: &Shape, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let count = shape.elem_count();
    let uniform = |rng: &mut ChaCha8Rng, lo: f64, up: f64| -> Vec<f64> {
        (0..count).map(|_| rng.random_range(lo..up)).collect()
    };
    let normal = |rng: &mut ChaCha8Rng, mean: f64, std: f64| -> Vec<f64> {
        (0..count)
            .map(|_| mean + std * rng.sample::<f64, _>(StandardNormal))
            .collect()
    };
    match init {
        Init::Const(c) => vec![c; count],
        Init::Uniform { lo, up } if lo < up => uniform(rng, lo, up),
        Init::Uniform { lo, .. } => vec![lo; count],
        Init::Randn { mean, stdev } => normal(rng, mean, stdev),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let std = non_linearity.gain() / (fan.for_shape(shape).max(1) as f64).sqrt();
            match dist {
                NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    uniform(rng, -bound, bound)
                }
                NormalOrUniform::Normal => normal(rng, 0.0, std),
            }
        }
    }
}

impl SimpleBackend for SeededVarMap {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let data = self.varmap.data();
        let mut vars = data.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(v) = vars.get(name) {
            let t = v.as_tensor();
            if t.shape() != &s {
                candle_core::bail!(
                    "shape mismatch for {name}: stored {:?}, asked for {s:?}",
                    t.shape()
                );
            }
            return Ok(t.clone());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ name_key(name));
        let values = draw(h, &s, &mut rng);
        let tensor = Tensor::from_vec(values, s, dev)?.to_dtype(dtype)?;
        let var = Var::from_tensor(&tensor)?;
        let out = var.as_tensor().clone();
        vars.insert(name.to_string(), var);
        Ok(out)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        let data = self.varmap.data();
        let vars = data.lock().unwrap_or_else(|e| e.into_inner());
        match vars.get(name) {
            Some(v) => Ok(v.as_tensor().clone()),
            None => candle_core::bail!("no variable named {name}"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        let data = self.varmap.data();
        let vars = data.lock().unwrap_or_else(|e| e.into_inner());
        vars.contains_key(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build(seed: u64) -> Vec<(String, Vec<f32>)> {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, seed, DType::F32, &Device::Cpu);
        let _a = candle_nn::linear(8, 4, vb.pp("a")).unwrap();
        let _b = candle_nn::linear(4, 2, vb.pp("b")).unwrap();
        let mut vars: Vec<(String, Vec<f32>)> = varmap
            .data()
            .lock()
            .unwrap()
            .iter()
            .map(|(k, v)| {
                (
                    k.clone(),
                    v.as_tensor().flatten_all().unwrap().to_vec1().unwrap(),
                )
            })
            .collect();
        vars.sort_by(|x, y| x.0.cmp(&y.0));
        vars
    }

    #[test]
    fn same_seed_same_start_other_seed_other_start() {
        let (a, b, c) = (build(3), build(3), build(4));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.len(), 4);
        // candle's linear: bias uniform in +-1/sqrt(fan_in), weight Kaiming normal.
        let bias = &a.iter().find(|(k, _)| k == "a.bias").unwrap().1;
        let bound = 1.0 / 8.0f32.sqrt();
        assert!(bias.iter().all(|x| x.abs() <= bound), "{bias:?}");
        let w = &a.iter().find(|(k, _)| k == "a.weight").unwrap().1;
        assert!(w.iter().any(|&x| x != w[0]) && w.iter().any(|&x| x.abs() > bound));
    }
}
