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
pub(crate) const ROTATIONS: [u32; 8] = [13, 15, 26, 6, 17, 29, 16, 24];
/// Skein's key-schedule parity constant.
pub(crate) const PARITY: u32 = 0x1BD1_1BDA;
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

/// The same two normals as [`box_muller`] in f64, from polynomials instead of the platform's
/// `ln`, `sin` and `cos`: what the f64 shaders compute (WGSL has no f64 `log`, `sin`, `cos`;
/// naga's f64 ones are invalid SPIR-V, gfx-rs/wgpu#6087), and since issue 20 what the CPU
/// computes in f64 too ([`normals`]): the same bits whatever the platform's libm (whose `sin`
/// and `ln` differ between C libraries and, through glibc's run-time choice of an FMA variant,
/// between CPUs), and arithmetic the CPU's lanes vectorize. Within 4 ulp of
/// `box_muller::<f64>` (unit test below).
///
/// −2 ln u1 with u1 = m / 2²⁵, m = 2 (r0 >> 8) + 1 odd: m = 2^e f, f in [√½, √2) scaled by an
/// exact power of two, ln f = 2 atanh(s), s = (f − 1)/(f + 1), fdlibm's e_log.c polynomial.
/// The angle 2π u2 = q π/2 + x with the quadrant q taken from the integer r1 >> 8 (exact) and
/// |x| ≤ π/4; sin x and cos x by fdlibm's k_sin.c and k_cos.c polynomials.
// Keep in sync with `normals` in shaders/noise_f64.wgsl.
#[inline]
pub fn normals_f64(r: [u32; 2]) -> [f64; 2] {
    let radius = (-2.0 * ln_odd_over_2_25(2 * (r[0] >> 8) + 1)).sqrt();
    let (c, s) = cos_sin_quarter_turns(r[1] >> 8);
    [radius * c, radius * s]
}

/// The two standard normals of the draw `r` in `T`: in f64 [`normals_f64`], the same bits on
/// every platform (no libm in them) and on every backend (the CPU's scalar path and lanes,
/// the f64 shaders); in f32 [`box_muller`], what the f32 shaders compute.
#[inline(always)]
pub fn normals<T: Real>(r: [u32; 2]) -> [T; 2] {
    if T::IS_F64 {
        normals_f64(r).map(T::from_f64)
    } else {
        box_muller::<T>(r)
    }
}

/// ln(m / 2²⁵) for an odd m < 2²⁵ (fdlibm e_log.c, without its special cases).
#[inline]
fn ln_odd_over_2_25(m: u32) -> f64 {
    let mut e = 31 - m.leading_zeros();
    // m · 2^−e in [1, 2), exact; the shader builds 2^−e as an f32 power of two.
    let mut f = m as f64 * f32::from_bits((127 - e) << 23) as f64;
    if f > std::f64::consts::SQRT_2 {
        f *= 0.5;
        e += 1;
    }
    ln_reduced(e as f64 - 25.0, f)
}

/// ln(2^k f) for f in [√½, √2]: the polynomial of [`ln_odd_over_2_25`] (which the CPU's lanes
/// reach with the same k and f by other exact operations).
// fdlibm's coefficients as published (the shader has the same digits).
#[allow(clippy::excessive_precision)]
#[inline(always)]
pub(crate) fn ln_reduced(k: f64, f: f64) -> f64 {
    const LG: [f64; 7] = [
        6.666666666666735130e-01,
        3.999999999940941908e-01,
        2.857142874366239149e-01,
        2.222219843214978396e-01,
        1.818357216161805012e-01,
        1.531383769920937332e-01,
        1.479819860511658591e-01,
    ];
    const LN2_HI: f64 = 6.93147180369123816490e-01;
    const LN2_LO: f64 = 1.90821492927058770002e-10;
    let f = f - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG[1] + w * (LG[3] + w * LG[5]));
    let t2 = z * (LG[0] + w * (LG[2] + w * (LG[4] + w * LG[6])));
    let hfsq = 0.5 * f * f;
    k * LN2_HI - ((hfsq - (s * (hfsq + (t2 + t1)) + k * LN2_LO)) - f)
}

/// cos and sin of 2π i / 2²⁴ for i < 2²⁴: the nearest quarter turn q from i's top bits, the
/// rest x = (i − q 2²²) π / 2²³ in [−π/4, π/4] (one rounding), fdlibm k_sin.c and k_cos.c.
// fdlibm's coefficients as published (the shader has the same digits).
#[inline]
fn cos_sin_quarter_turns(i: u32) -> (f64, f64) {
    let (q, x) = quarter_turn(i);
    let (cos, sin) = cos_sin_reduced(x);
    match q & 3 {
        0 => (cos, sin),
        1 => (-sin, cos),
        2 => (-cos, -sin),
        _ => (sin, -cos),
    }
}

/// The quarter turn q nearest to 2π i / 2²⁴ and the rest x in [−π/4, π/4], for
/// [`cos_sin_quarter_turns`].
#[inline(always)]
pub(crate) fn quarter_turn(i: u32) -> (u32, f64) {
    let q = (i + (1 << 21)) >> 22;
    (q, (i as i32 - (q << 22) as i32) as f64 * (std::f64::consts::PI / 8_388_608.0))
}

/// cos x and sin x for |x| ≤ π/4, the polynomials of [`cos_sin_quarter_turns`].
// fdlibm's coefficients as published (the shader has the same digits).
#[allow(clippy::excessive_precision)]
#[inline(always)]
pub(crate) fn cos_sin_reduced(x: f64) -> (f64, f64) {
    const S: [f64; 6] = [
        -1.66666666666666324348e-01,
        8.33333333332248946124e-03,
        -1.98412698298579493134e-04,
        2.75573137070700676789e-06,
        -2.50507602534068634195e-08,
        1.58969099521155010221e-10,
    ];
    const C: [f64; 6] = [
        4.16666666666666019037e-02,
        -1.38888888888741095749e-03,
        2.48015872894767294178e-05,
        -2.75573143513906633035e-07,
        2.08757232129817482790e-09,
        -1.13596475577881948265e-11,
    ];
    let z = x * x;
    let sin = x + z * x * (S[0] + z * (S[1] + z * (S[2] + z * (S[3] + z * (S[4] + z * S[5])))));
    let w = z * z;
    let r = z * (C[0] + z * (C[1] + z * C[2])) + w * w * (C[3] + z * (C[4] + z * C[5]));
    (1.0 - (0.5 * z - z * r), sin)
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
        (0..n).map(|j| normals::<T>(threefry([START_STEP, j as u32], self.key))[0]).collect()
    }

    /// Advance every z_j from the start of step `step` to its middle and its end.
    // Keep in sync with the `{{NOISE_STEP}}` block of shaders/ring.wgsl.
    #[inline]
    pub fn advance(&self, step: u32, z: &mut [T], mid: &mut [T]) {
        for j in 0..z.len() {
            let [n0, n1] = normals::<T>(threefry([step, j as u32], self.key));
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

    /// The polynomials of the f64 shaders against the platform's `ln`, `sin`, `cos`: ln u1
    /// and sin, cos of the reduced angle within 1 ulp, the normals within 4 ulp of the radius
    /// of `box_muller::<f64>` (whose angle 2π u2 is itself rounded), over 2·10⁵ random words
    /// and the ends of both ranges (u1 near 0, 1 and √2/2, every quarter turn and halfway).
    #[test]
    fn polynomial_normals_are_the_platform_normals_to_round_off() {
        let key = ring_key(3, 9);
        let mut words: Vec<[u32; 2]> = (0..200_000u32).map(|k| threefry([k, 1], key)).collect();
        for lo in [0u32, 1, 2, 255, 256, 0x7fff_ffff, 0xb504_f333, u32::MAX - 255, u32::MAX] {
            for q in 0..8u32 {
                words.push([lo, q << 29]);
                words.push([lo, (q << 29).wrapping_sub(256)]);
            }
        }
        let ulps = |a: f64, b: f64, of: f64| (a - b).abs() / (of.abs() * f64::EPSILON);
        let (mut ln, mut trig, mut both) = (0.0f64, 0.0f64, 0.0f64);
        for r in words {
            let m = 2 * (r[0] >> 8) + 1;
            let want = (m as f64 / 33_554_432.0).ln();
            ln = ln.max(ulps(ln_odd_over_2_25(m), want, want));
            let i = r[1] >> 8;
            let (c, s) = cos_sin_quarter_turns(i);
            let q = (i + (1 << 21)) >> 22;
            let x = (i as f64 - q as f64 * 4_194_304.0) * (std::f64::consts::PI / 8_388_608.0);
            let (wc, ws) = match q & 3 {
                0 => (x.cos(), x.sin()),
                1 => (-x.sin(), x.cos()),
                2 => (-x.cos(), -x.sin()),
                _ => (x.sin(), -x.cos()),
            };
            trig = trig.max(ulps(c, wc, wc)).max(ulps(s, ws, ws));
            let want = box_muller::<f64>(r);
            let radius = want[0].hypot(want[1]);
            for (a, b) in normals_f64(r).iter().zip(want) {
                both = both.max(ulps(*a, b, radius));
            }
        }
        eprintln!("ln {ln} ulp, cos/sin {trig} ulp, normals {both} ulp of the radius");
        assert!(ln <= 1.0 && trig <= 1.0 && both <= 4.0);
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
