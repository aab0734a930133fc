//! The sphere of approach directions cut into 32 non-overlapping sectors of equal area.
//!
//! Sectors are the cells of a grid of 4 polar bands x 8 azimuth bins around the frame's
//! +y axis (the camera's up; approaches near -y are top-down grasps and fall in band 0).
//! Bands are equal steps in cos(polar angle), so every cell has area 4 pi / 32. A sector's centre is the direction at the middle of its cell; the
//! benchmark uses it as the cone axis.

use nalgebra::{Unit, Vector3};
use serde::Serialize;

/// Bands in cos(polar angle) and azimuth bins.
const BANDS: usize = 4;
const AZIMUTH_BINS: usize = 8;
pub const SECTOR_COUNT: usize = BANDS * AZIMUTH_BINS;

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sector {
    pub index: usize,
    /// Centre direction (unit).
    pub centre: [f64; 3],
    /// Bounds of the cell: cos(polar) in [cos_min, cos_max), azimuth in [az_min, az_max).
    pub cos_min: f64,
    pub cos_max: f64,
    pub azimuth_min: f64,
    pub azimuth_max: f64,
}

fn band_bounds(band: usize) -> (f64, f64) {
    let step = 2.0 / BANDS as f64;
    (-1.0 + band as f64 * step, -1.0 + (band + 1) as f64 * step)
}

fn azimuth_bounds(bin: usize) -> (f64, f64) {
    let step = std::f64::consts::TAU / AZIMUTH_BINS as f64;
    (
        -std::f64::consts::PI + bin as f64 * step,
        -std::f64::consts::PI + (bin + 1) as f64 * step,
    )
}

/// Direction from cos(polar) about +y and azimuth (measured in the z-x plane from +z).
fn direction(cos_polar: f64, azimuth: f64) -> Vector3<f64> {
    let sin_polar = (1.0 - cos_polar * cos_polar).max(0.0).sqrt();
    Vector3::new(
        sin_polar * azimuth.sin(),
        cos_polar,
        sin_polar * azimuth.cos(),
    )
}

/// All 32 sectors, index = band * 8 + azimuth bin.
pub fn sectors() -> Vec<Sector> {
    (0..SECTOR_COUNT)
        .map(|index| {
            let (band, bin) = (index / AZIMUTH_BINS, index % AZIMUTH_BINS);
            let (cos_min, cos_max) = band_bounds(band);
            let (azimuth_min, azimuth_max) = azimuth_bounds(bin);
            let c =
                direction((cos_min + cos_max) / 2.0, (azimuth_min + azimuth_max) / 2.0).normalize();
            Sector {
                index,
                centre: [c.x, c.y, c.z],
                cos_min,
                cos_max,
                azimuth_min,
                azimuth_max,
            }
        })
        .collect()
}

/// The one sector a direction falls in. The top boundary cos = 1 belongs to the last
/// band and azimuth pi to the last bin, so every unit direction has exactly one sector.
pub fn sector_of(direction: &Unit<Vector3<f64>>) -> usize {
    let d = direction.as_ref();
    let cos_polar = d.y.clamp(-1.0, 1.0);
    let band = (((cos_polar + 1.0) / 2.0 * BANDS as f64).floor() as usize).min(BANDS - 1);
    let azimuth = d.x.atan2(d.z);
    let t = (azimuth + std::f64::consts::PI) / std::f64::consts::TAU;
    let bin = ((t * AZIMUTH_BINS as f64).floor() as usize).min(AZIMUTH_BINS - 1);
    band * AZIMUTH_BINS + bin
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn centres_fall_in_their_own_sector() {
        for s in sectors() {
            let c = Unit::new_normalize(Vector3::from(s.centre));
            assert_eq!(sector_of(&c), s.index);
        }
    }

    #[test]
    fn poles_and_seams_have_one_sector() {
        for d in [
            Vector3::y(),
            -Vector3::y(),
            -Vector3::z(),
            Vector3::new(-1e-18, 0.0, -1.0),
        ] {
            assert!(sector_of(&Unit::new_normalize(d)) < SECTOR_COUNT);
        }
    }

    #[test]
    fn sectors_have_equal_area() {
        // Monte Carlo over a deterministic Fibonacci sphere: each sector gets ~1/32.
        let n = 64_000;
        let mut counts = [0usize; SECTOR_COUNT];
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        for i in 0..n {
            let y = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - y * y).sqrt();
            let t = golden * i as f64;
            counts[sector_of(&Unit::new_normalize(Vector3::new(
                r * t.cos(),
                y,
                r * t.sin(),
            )))] += 1;
        }
        for c in counts {
            assert!(
                (c as f64 / n as f64 - 1.0 / 32.0).abs() < 0.002,
                "{counts:?}"
            );
        }
    }

    proptest! {
        #[test]
        fn every_direction_is_in_exactly_one_cell(x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0) {
            prop_assume!(x * x + y * y + z * z > 1e-9);
            let d = Unit::new_normalize(Vector3::new(x, y, z));
            let k = sector_of(&d);
            let inside: Vec<usize> = sectors()
                .iter()
                .filter(|s| {
                    let az = d.x.atan2(d.z);
                    let cos_ok = (d.y >= s.cos_min && d.y < s.cos_max) || (s.cos_max >= 1.0 && d.y >= 1.0);
                    let az_ok = (az >= s.azimuth_min && az < s.azimuth_max)
                        || (s.azimuth_max >= std::f64::consts::PI && az >= std::f64::consts::PI);
                    cos_ok && az_ok
                })
                .map(|s| s.index)
                .collect();
            prop_assert_eq!(inside, vec![k]);
        }
    }
}
