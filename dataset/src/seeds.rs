//! Deriving independent seeds from a parent seed, so that every object, view and
//! grasp batch has its own stream whatever the order or thread that produces it.

/// SplitMix64 of `seed` combined with `index`.
pub fn mix(seed: u64, index: u64) -> u64 {
    let mut z = seed ^ index.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A named sub-stream (objects, views, grasps...) of `seed`.
pub fn stream(seed: u64, name: &str) -> u64 {
    name.bytes()
        .fold(mix(seed, 0x5eed), |s, b| mix(s, b as u64))
}
