//! Fixed, platform-independent seed arithmetic shared by every seeded choice (shapes, camera
//! poses and noise, dataset splits, the loader). std's hasher is randomized per process and
//! `rand`'s `StdRng` may change between versions, so neither can make reproducible files.

/// SplitMix64's output function: spreads nearby inputs (0, 1, 2, …) over unrelated values.
#[must_use]
pub fn finalize(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One SplitMix64 step: the golden-ratio increment, then [`finalize`].
#[must_use]
pub fn splitmix64(x: u64) -> u64 {
    finalize(x.wrapping_add(GOLDEN))
}

/// `seed` mixed with two counters (e.g. an epoch and a sample position).
#[must_use]
pub fn mix(seed: u64, a: u64, b: u64) -> u64 {
    finalize(seed ^ a.wrapping_mul(GOLDEN) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F).rotate_left(31))
}

/// FNV-1a, 64 bits: a fixed hash of names (categories, models) for seeds.
#[must_use]
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// 2⁶⁴ / φ, SplitMix64's increment.
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_pinned() {
        // Changing any of these changes every dataset and shape gascn has made.
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(splitmix64(0), 0xe220_a839_7b1d_cdaf);
        assert_ne!(mix(1, 2, 3), mix(1, 3, 2));
    }
}
