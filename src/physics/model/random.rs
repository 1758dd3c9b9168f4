//! The counter-based uniform draws of the seeded starts and the mass draws (the noise has its
//! own generator, [`super::noise`]): the same numbers on every machine and thread count.

/// SplitMix64: the finalizer of a 64-bit counter, used as a counter-based generator.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform number in [−1, 1) for (seed, counter), the same on every machine.
pub fn uniform(seed: u64, counter: u64) -> f64 {
    let r = splitmix64(splitmix64(seed) ^ counter);
    (r >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}
