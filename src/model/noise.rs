//! Colored noise on the sense axes (eq. 8): an Ornstein–Uhlenbeck process per gyroscope, drawn
//! from a counter-based generator so that the CPU and the GPU see the same numbers.
//!
//! Generator: Threefry-2x32 with 20 rounds (Salmon et al., "Parallel random numbers: as easy as
//! 1, 2, 3", SC 2011), 32-bit adds, rotations and xors only, so that WGSL (no 64-bit integers)
//! computes it bit for bit. Keep in sync with shaders/noise.wgsl.
//!
//! Streams: the key of a ring is `threefry((point_lo, point_hi), (seed_lo, seed_hi ^ TAG))` for
//! its grid point and the realization's seed; draw (step k, gyroscope j) is
//! `threefry((k, j), key)`, two words turned into two standard normals by Box–Muller; the OU
//! start of gyroscope j uses step `u32::MAX`.

use super::real::Real;

/// Rotation constants of Threefry-2x32 (Random123's `R_32x2`).
const ROTATIONS: [u32; 8] = [13, 15, 26, 6, 17, 29, 16, 24];
/// Skein's key-schedule parity constant.
const PARITY: u32 = 0x1BD1_1BDA;
/// Mixed into the high seed word of noise keys, apart from every other use of the seed.
pub const NOISE_TAG: u32 = 0x6E6F_6973; // "nois"
/// Counter step of the OU process's stationary start.
pub const START_STEP: u32 = u32::MAX;

/// Threefry-2x32-20 of `counter` under `key`.
// Keep in sync with `threefry` in shaders/noise.wgsl.
pub fn threefry(counter: [u32; 2], key: [u32; 2]) -> [u32; 2] {
    let ks = [key[0], key[1], PARITY ^ key[0] ^ key[1]];
    let mut x0 = counter[0].wrapping_add(ks[0]);
    let mut x1 = counter[1].wrapping_add(ks[1]);
    for round in 0..20 {
        x0 = x0.wrapping_add(x1);
        x1 = x1.rotate_left(ROTATIONS[round % 8]);
        x1 ^= x0;
        if round % 4 == 3 {
            let s = round / 4 + 1;
            x0 = x0.wrapping_add(ks[s % 3]);
            x1 = x1.wrapping_add(ks[(s + 1) % 3]).wrapping_add(s as u32);
        }
    }
    [x0, x1]
}

/// The noise key of grid point `point` in the realization with seed `seed`.
pub fn ring_key(seed: u64, point: u64) -> [u32; 2] {
    threefry([point as u32, (point >> 32) as u32], [seed as u32, (seed >> 32) as u32 ^ NOISE_TAG])
}

/// Two standard normal numbers from two random words (Box–Muller): u1 = (r0 >> 8 + ½) / 2²⁴ in
/// (0, 1), u2 = (r1 >> 8) / 2²⁴ in [0, 1), both exact in f32.
// Keep in sync with `box_muller` in shaders/noise.wgsl.
pub fn box_muller<T: Real>(r: [u32; 2]) -> [T; 2] {
    let scale = T::from_f64(1.0 / 16_777_216.0);
    let u1 = (T::from_f64((r[0] >> 8) as f64) + T::from_f64(0.5)) * scale;
    let u2 = T::from_f64((r[1] >> 8) as f64) * scale;
    let radius = (T::from_f64(-2.0) * u1.ln()).sqrt();
    let angle = T::from_f64(std::f64::consts::TAU) * u2;
    [radius * angle.cos(), radius * angle.sin()]
}

/// The OU noise of one ring in dimensionless form, for an RK4 step h: z_j(τ) has unit variance
/// and correlation exp(−|τ − σ|/θ), θ = τ_c w0, and enters Y_j'' as q_j z_j.
#[derive(Clone, Debug, PartialEq)]
pub struct Noise<T> {
    pub key: [u32; 2],
    /// q_j = sqrt(D / τ_c) / (m_j w0² L).
    pub gain: Vec<T>,
    /// Exact OU update over half a step: z ← a z + b ξ, a = exp(−h / 2θ), b = sqrt(1 − a²).
    pub decay: T,
    pub kick: T,
}

impl<T: Real> Noise<T> {
    /// Stationary start z_j(0) ~ N(0, 1).
    pub fn start(&self, n: usize) -> Vec<T> {
        (0..n).map(|j| box_muller::<T>(threefry([START_STEP, j as u32], self.key))[0]).collect()
    }

    /// Advance every z_j from the start of step `step` to its middle and its end.
    // Keep in sync with the `{{NOISE_STEP}}` block of shaders/ring.wgsl.
    #[inline]
    pub fn advance(&self, step: u32, z: &mut [T], mid: &mut [T]) {
        for j in 0..z.len() {
            let [n0, n1] = box_muller::<T>(threefry([step, j as u32], self.key));
            mid[j] = self.decay * z[j] + self.kick * n0;
            z[j] = self.decay * mid[j] + self.kick * n1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random123's known answers for threefry2x32_20 (kat_vectors).
    #[test]
    fn threefry_matches_the_published_known_answers() {
        assert_eq!(threefry([0, 0], [0, 0]), [0x6b20_0159, 0x99ba_4efe]);
        assert_eq!(
            threefry([u32::MAX, u32::MAX], [u32::MAX, u32::MAX]),
            [0x1cb9_96fc, 0xbb00_2be7]
        );
        assert_eq!(
            threefry([0x243f_6a88, 0x85a3_08d3], [0x1319_8a2e, 0x0370_7344]),
            [0xc492_3a9c, 0x483d_f7a0]
        );
    }

    /// Moments of 2·10⁵ uniforms and normals of one stream, each within about 5 standard
    /// errors of its exact value.
    #[test]
    fn uniform_and_normal_draws_have_the_right_moments() {
        let key = ring_key(7, 3);
        let m = 100_000u32;
        let (mut u, mut u2) = (0.0, 0.0);
        let (mut s1, mut s2, mut s3, mut s4, mut cross) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 0..m {
            let r = threefry([k, 0], key);
            for w in r {
                let x = w as f64 / 4_294_967_296.0;
                u += x;
                u2 += x * x;
            }
            let [a, b] = box_muller::<f64>(r);
            for x in [a, b] {
                s1 += x;
                s2 += x * x;
                s3 += x * x * x;
                s4 += x * x * x * x;
            }
            cross += a * b;
        }
        let c = 2.0 * m as f64;
        let se = |var: f64| 5.0 * (var / c).sqrt();
        assert!((u / c - 0.5).abs() < se(1.0 / 12.0), "uniform mean {}", u / c);
        assert!((u2 / c - 1.0 / 3.0).abs() < se(4.0 / 45.0), "uniform 2nd moment {}", u2 / c);
        assert!((s1 / c).abs() < se(1.0), "normal mean {}", s1 / c);
        assert!((s2 / c - 1.0).abs() < se(2.0), "normal variance {}", s2 / c);
        assert!((s3 / c).abs() < se(15.0), "normal 3rd moment {}", s3 / c);
        assert!((s4 / c - 3.0).abs() < se(96.0), "normal 4th moment {}", s4 / c);
        assert!((cross / (c / 2.0)).abs() < 5.0 / (c / 2.0).sqrt(), "pair correlation");
    }

    /// The OU process of one gyroscope: variance 1 and correlation exp(−lag/θ), from 4·10⁵
    /// exact half-step updates (θ = 20 half-steps, so about 10⁴ correlation times).
    #[test]
    fn ou_process_has_unit_variance_and_exponential_correlation() {
        let theta = 20.0;
        let a = (-1.0f64 / theta).exp();
        let noise =
            Noise { key: ring_key(11, 0), gain: vec![1.0], decay: a, kick: (1.0 - a * a).sqrt() };
        let mut z = noise.start(1);
        let mut mid = vec![0.0];
        let mut path = Vec::with_capacity(400_000);
        for k in 0..200_000u32 {
            noise.advance(k, &mut z, &mut mid);
            path.push(mid[0]);
            path.push(z[0]);
        }
        let len = path.len() as f64;
        let mean = path.iter().sum::<f64>() / len;
        let var = path.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / len;
        // Relative standard error of an OU variance estimate ≈ sqrt(θ / len) ≈ 0.7 %.
        assert!((var - 1.0).abs() < 0.04, "variance {var}");
        for lag in [10usize, 20, 40] {
            let c = path.windows(lag + 1).map(|w| (w[0] - mean) * (w[lag] - mean)).sum::<f64>()
                / (len - lag as f64)
                / var;
            let want = (-(lag as f64) / theta).exp();
            assert!((c - want).abs() < 0.04, "lag {lag}: correlation {c}, want {want}");
        }
    }
}
