//! What a benchmark run measures, and the per-unit seeds that make it deterministic.

use capgrasp_sim::EvalConfig;
use serde::{Deserialize, Serialize};

use crate::coverage::CoverageRule;
use crate::method::MAX_GRASPS;
use crate::sectors::SECTOR_COUNT;

use super::error::BenchError;

/// The paper's half-angles, degrees.
pub const DEFAULT_ALPHAS_DEG: [f64; 5] = [30.0, 45.0, 60.0, 75.0, 90.0];
/// The paper's grasps per sector.
pub const DEFAULT_GRASPS_PER_SECTOR: usize = 200;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchConfig {
    /// Method names from the [`crate::Registry`].
    pub methods: Vec<String>,
    /// Cone half-angles, degrees, each in (0, 180].
    pub alphas_deg: Vec<f64>,
    /// Grasps each method is asked for per sector (the paper: 200).
    pub grasps_per_sector: usize,
    /// Sector indices to run (the paper: all 32).
    pub sectors: Vec<usize>,
    pub seed: u64,
    pub coverage: CoverageRule,
    /// Simulator settings; its `seed` is replaced by each unit's seed.
    pub eval: EvalConfig,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            methods: vec!["antipodal".into()],
            alphas_deg: DEFAULT_ALPHAS_DEG.to_vec(),
            grasps_per_sector: DEFAULT_GRASPS_PER_SECTOR,
            sectors: (0..SECTOR_COUNT).collect(),
            seed: 0,
            coverage: CoverageRule::default(),
            eval: EvalConfig::default(),
        }
    }
}

/// What a CLI run or a benchmark job asks for, before defaults are filled in.
#[derive(Clone, Debug, Default)]
pub struct BenchRequest {
    /// Empty: every available method.
    pub methods: Vec<String>,
    pub alphas_deg: Vec<f64>,
    pub grasps_per_sector: usize,
    /// Empty: all sectors.
    pub sectors: Vec<usize>,
    pub seed: u64,
    /// Replaces the simulator's default stage.
    pub stage: Option<capgrasp_sim::Stage>,
}

impl BenchConfig {
    /// The one place the CLI's and the job's requests become a configuration, so a
    /// command line and a job payload with the same fields run the same units.
    /// Not validated: call [`BenchConfig::validate`].
    pub fn from_request(request: BenchRequest, available_methods: &[&str]) -> Self {
        let mut config = BenchConfig {
            methods: if request.methods.is_empty() {
                available_methods.iter().map(|m| m.to_string()).collect()
            } else {
                request.methods
            },
            alphas_deg: request.alphas_deg,
            grasps_per_sector: request.grasps_per_sector,
            sectors: if request.sectors.is_empty() {
                (0..SECTOR_COUNT).collect()
            } else {
                request.sectors
            },
            seed: request.seed,
            ..BenchConfig::default()
        };
        if let Some(stage) = request.stage {
            config.eval.stage = stage;
        }
        config
    }

    pub fn validate(&self) -> Result<(), BenchError> {
        let bad = |m: String| Err(BenchError::BadInput(m));
        if self.methods.is_empty() {
            return bad("give at least one method".into());
        }
        if let Some(m) = first_duplicate(&self.methods) {
            return bad(format!("method {m} is listed twice"));
        }
        if self.alphas_deg.is_empty() {
            return bad("give at least one half-angle alpha".into());
        }
        if let Some(a) = self
            .alphas_deg
            .iter()
            .find(|a| !(a.is_finite() && **a > 0.0 && **a <= 180.0))
        {
            return bad(format!("alpha {a} must be in (0, 180] degrees"));
        }
        let alpha_bits: Vec<u64> = self.alphas_deg.iter().map(|a| a.to_bits()).collect();
        if let Some(a) = first_duplicate(&alpha_bits) {
            return bad(format!("alpha {} is listed twice", f64::from_bits(*a)));
        }
        if self.grasps_per_sector == 0 || self.grasps_per_sector > MAX_GRASPS {
            return bad(format!(
                "grasps per sector must be in 1..={MAX_GRASPS}, got {}",
                self.grasps_per_sector
            ));
        }
        if self.sectors.is_empty() {
            return bad("give at least one sector".into());
        }
        if let Some(s) = self.sectors.iter().find(|s| **s >= SECTOR_COUNT) {
            return bad(format!("sector {s} does not exist (0..{SECTOR_COUNT})"));
        }
        if let Some(s) = first_duplicate(&self.sectors) {
            return bad(format!("sector {s} is listed twice"));
        }
        let c = &self.coverage;
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(c.max_angle_deg) || !positive(c.max_distance_m) {
            return bad("the coverage thresholds must be positive".into());
        }
        self.eval
            .validate()
            .map_err(|e| BenchError::BadInput(format!("simulator settings: {e}")))
    }

    /// The settings every stored unit of a results folder must share: resuming with
    /// other values would mix incomparable numbers.
    pub fn fingerprint(&self) -> serde_json::Value {
        let mut eval = self.eval.clone();
        eval.seed = 0;
        serde_json::json!({
            "grasps_per_sector": self.grasps_per_sector,
            "seed": self.seed,
            "coverage": self.coverage,
            "eval": eval,
        })
    }
}

fn first_duplicate<T: PartialEq>(items: &[T]) -> Option<&T> {
    items
        .iter()
        .enumerate()
        .find(|(i, a)| items[..*i].contains(a))
        .map(|(_, a)| a)
}

/// The seed of one unit: a hash of the run seed and the unit's names, so it does not
/// depend on the order, the thread or which other units run (`--objects N` included).
pub fn unit_seed(seed: u64, object: &str, method: &str, alpha_deg: f64, sector: usize) -> u64 {
    // FNV-1a over the fields, then a splitmix64 finaliser to spread the bits.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    eat(&seed.to_le_bytes());
    eat(object.as_bytes());
    eat(&[0xff]);
    eat(method.as_bytes());
    eat(&[0xff]);
    eat(&alpha_deg.to_bits().to_le_bytes());
    eat(&(sector as u64).to_le_bytes());
    let mut z = h;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_protocol_and_valid() {
        let c = BenchConfig::default();
        c.validate().unwrap();
        assert_eq!(c.sectors.len(), 32);
        assert_eq!(c.grasps_per_sector, 200);
        assert_eq!(c.alphas_deg, vec![30.0, 45.0, 60.0, 75.0, 90.0]);
    }

    #[test]
    fn bad_settings_are_explained() {
        let with = |f: fn(&mut BenchConfig)| {
            let mut c = BenchConfig::default();
            f(&mut c);
            c.validate().unwrap_err().to_string()
        };
        assert!(with(|c| c.alphas_deg = vec![0.0]).contains("alpha"));
        assert!(with(|c| c.alphas_deg = vec![30.0, 30.0]).contains("twice"));
        assert!(with(|c| c.grasps_per_sector = 0).contains("grasps per sector"));
        assert!(with(|c| c.sectors = vec![32]).contains("sector 32"));
        assert!(with(|c| c.methods.clear()).contains("method"));
    }

    #[test]
    fn unit_seeds_differ_per_field_and_repeat() {
        let s = unit_seed(1, "mug", "antipodal", 30.0, 3);
        assert_eq!(s, unit_seed(1, "mug", "antipodal", 30.0, 3));
        for other in [
            unit_seed(2, "mug", "antipodal", 30.0, 3),
            unit_seed(1, "mug2", "antipodal", 30.0, 3),
            unit_seed(1, "mug", "capgrasp-cr", 30.0, 3),
            unit_seed(1, "mug", "antipodal", 45.0, 3),
            unit_seed(1, "mug", "antipodal", 30.0, 4),
        ] {
            assert_ne!(s, other);
        }
    }
}
