//! The colored noise of [`LANES`] rings side by side: each lane's Ornstein–Uhlenbeck path drawn
//! from its ring's own counter-based stream, the Threefry rounds and the polynomial Box–Muller
//! of all lanes computed in one loop over lanes (vectorized like the rest of the kernel).
//!
//! Each lane performs exactly the operations of the scalar path (`NoisePath` in
//! src/physics/integrate.rs, [`Noise::advance`], [`threefry`], [`normals_f64`]), so its forcing is the
//! scalar one bit for bit (tests below).

use crate::physics::model::noise::{
    cos_sin_reduced, ln_reduced, quarter_turn, Noise, PARITY, ROTATIONS,
};
#[cfg(test)]
use crate::physics::model::noise::{normals_f64, threefry};
use crate::physics::model::{Physical, RingParams};
use crate::physics::plan::{step, Plan};

use super::{Lane, LANES, ZERO};

/// A word per lane.
type Words = [u32; LANES];

/// The OU state z_j of every lane and the sense-axis forcing q_j z_j at the start, the middle
/// and the end of the current step (`forcing[stage][j][l]`).
pub(super) struct LaneNoise<const N: usize> {
    /// Threefry's key schedule of each lane's ring: k0, k1 and the parity word.
    schedule: [Words; 3],
    gain: [Lane; N],
    decay: Lane,
    kick: Lane,
    z: [Lane; N],
    pub(super) forcing: [[Lane; N]; 3],
}

impl<const N: usize> LaneNoise<N> {
    /// The noise of the rings `models` (one per lane, each noisy), at their stationary starts.
    pub(super) fn new(models: &[Physical], plan: &Plan) -> Self {
        let noises: Vec<Noise<f64>> = models
            .iter()
            .map(|m| {
                let ring: RingParams<f64> = m.ring();
                m.noise(&ring, step(&ring, plan)).expect("a noisy ring")
            })
            .collect();
        let starts: Vec<Vec<f64>> = noises.iter().map(|x| x.start(N)).collect();
        let key = |l: usize| noises[l].key;
        LaneNoise {
            schedule: [
                std::array::from_fn(|l| key(l)[0]),
                std::array::from_fn(|l| key(l)[1]),
                std::array::from_fn(|l| PARITY ^ key(l)[0] ^ key(l)[1]),
            ],
            gain: std::array::from_fn(|j| std::array::from_fn(|l| noises[l].gain[j])),
            decay: std::array::from_fn(|l| noises[l].decay),
            kick: std::array::from_fn(|l| noises[l].kick),
            z: std::array::from_fn(|j| std::array::from_fn(|l| starts[l][j])),
            forcing: [[ZERO; N]; 3],
        }
    }

    /// Draw the noise of step `step` (`NoisePath::advance`, `Noise::advance`); `WIDE`: the
    /// AVX-512 build (see [`draws`]).
    #[inline(always)]
    pub(super) fn advance<const WIDE: bool>(&mut self, step: u64) {
        for j in 0..N {
            for l in 0..LANES {
                self.forcing[0][j][l] = self.gain[j][l] * self.z[j][l];
            }
        }
        for j in 0..N {
            let [n0, n1] = draws::<WIDE>([step as u32, j as u32], &self.schedule);
            for l in 0..LANES {
                let mid = self.decay[l] * self.z[j][l] + self.kick[l] * n0[l];
                self.z[j][l] = self.decay[l] * mid + self.kick[l] * n1[l];
                self.forcing[1][j][l] = self.gain[j][l] * mid;
                self.forcing[2][j][l] = self.gain[j][l] * self.z[j][l];
            }
        }
    }
}

/// The two normals of every lane for `counter`: `normals_f64` of `threefry` of `counter`
/// under the lane's key (src/physics/model/noise.rs), the same values by the same arithmetic, in one
/// of two shapes that give the same bits. `WIDE` (AVX-512): one lane's rounds and Box–Muller
/// after the other, in a loop over lanes that LLVM vectorizes whole; with the rounds taken
/// one at a time across all lanes, its straight-line vectorizer had left half of the lanes'
/// rounds scalar there (two thirds of a noisy N = 3 scan's samples on Zen 4). On AVX2 (Zen 3)
/// the rounds across the lanes, then the Box–Muller of every lane, measured faster: noisy
/// N = 3 and N = 8 λ maps 1.07× and 1.09× the lane after lane loop (whole scans).
#[inline(always)]
fn draws<const WIDE: bool>(counter: [u32; 2], ks: &[Words; 3]) -> [Lane; 2] {
    if !WIDE {
        return normals(threefry_lanes(counter, ks));
    }
    let mut out = [ZERO; 2];
    for l in 0..LANES {
        let r = threefry_one(counter, [ks[0][l], ks[1][l], ks[2][l]]);
        [out[0][l], out[1][l]] = normal_pair(r);
    }
    out
}

/// [`threefry_one`] of one `counter` under every lane's key schedule, a round at a time across
/// the lanes (the AVX2 shape of [`draws`]).
#[inline(always)]
fn threefry_lanes(counter: [u32; 2], ks: &[Words; 3]) -> [Words; 2] {
    let mut x0: Words = std::array::from_fn(|l| counter[0].wrapping_add(ks[0][l]));
    let mut x1: Words = std::array::from_fn(|l| counter[1].wrapping_add(ks[1][l]));
    macro_rules! rounds {
        ($($round:literal)*) => {$(
            for l in 0..LANES {
                x0[l] = x0[l].wrapping_add(x1[l]);
                x1[l] = x1[l].rotate_left(ROTATIONS[$round % 8]);
                x1[l] ^= x0[l];
            }
            if $round % 4 == 3 {
                let s: usize = $round / 4 + 1;
                for l in 0..LANES {
                    x0[l] = x0[l].wrapping_add(ks[s % 3][l]);
                    x1[l] = x1[l].wrapping_add(ks[(s + 1) % 3][l]).wrapping_add(s as u32);
                }
            }
        )*};
    }
    rounds!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19);
    [x0, x1]
}

/// Threefry-2x32-20 of `counter` under the key schedule `ks` (k0, k1, parity word):
/// `threefry`, its rounds written out so that each rotation is a constant. (`threefry` itself,
/// inlined into `draws`, kept its loop over rounds there: noisy scans ran 4× slower.)
#[inline(always)]
fn threefry_one(counter: [u32; 2], ks: [u32; 3]) -> [u32; 2] {
    let mut x0 = counter[0].wrapping_add(ks[0]);
    let mut x1 = counter[1].wrapping_add(ks[1]);
    macro_rules! rounds {
        ($($round:literal)*) => {$(
            x0 = x0.wrapping_add(x1);
            x1 = x1.rotate_left(ROTATIONS[$round % 8]);
            x1 ^= x0;
            if $round % 4 == 3 {
                let s: usize = $round / 4 + 1;
                x0 = x0.wrapping_add(ks[s % 3]);
                x1 = x1.wrapping_add(ks[(s + 1) % 3]).wrapping_add(s as u32);
            }
        )*};
    }
    rounds!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19);
    [x0, x1]
}

/// `normals_f64` of two words, the same values by the same arithmetic, with its two
/// branches as selects (so that a loop over lanes of it vectorizes): the reduction of
/// m = 2 (r0 >> 8) + 1 to 2^e f, f in [1, 2), read from m's f64 bits rather than from its
/// leading zeros and an f32 power of two (both exact), and the quarter turn's choice of ±cos,
/// ±sin by swaps and sign flips.
#[inline(always)]
fn normal_pair(r: [u32; 2]) -> [f64; 2] {
    let m = 2 * (r[0] >> 8) + 1;
    let bits = (m as f64).to_bits();
    let f = f64::from_bits((bits & ((1 << 52) - 1)) | (1023 << 52));
    let big = f > std::f64::consts::SQRT_2;
    let e = (bits >> 52) as u32 - 1023 + big as u32;
    let f = if big { f * 0.5 } else { f };
    let radius = (-2.0 * ln_reduced(e as f64 - 25.0, f)).sqrt();
    let (q, x) = quarter_turn(r[1] >> 8);
    let (c, s) = cos_sin_reduced(x);
    // q = 0: (cos, sin), 1: (−sin, cos), 2: (−cos, −sin), 3: (sin, −cos).
    let (a, b) = if q & 1 == 1 { (s, c) } else { (c, s) };
    [
        radius * if q.wrapping_add(1) & 2 != 0 { -a } else { a },
        radius * if q & 2 != 0 { -b } else { b },
    ]
}

/// [`normal_pair`] of every lane's two words, in a loop over lanes.
#[inline(always)]
fn normals(r: [Words; 2]) -> [Lane; 2] {
    let mut out = [ZERO; 2];
    for l in 0..LANES {
        [out[0][l], out[1][l]] = normal_pair([r[0][l], r[1][l]]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::model::noise::ring_key;

    /// Every lane's Threefry words and normals are the scalar ones bit for bit: the draws of
    /// several counters, random words, and words at the ends of both ranges (r0 >> 8 near 0
    /// and 2²⁴, and at √½ where the logarithm's reduction switches; every quarter turn of r1).
    #[test]
    fn lane_draws_equal_the_scalar_draws_exactly() {
        let keys: [[u32; 2]; LANES] = std::array::from_fn(|l| ring_key(5, l as u64 * 977));
        let ks = [keys.map(|k| k[0]), keys.map(|k| k[1]), keys.map(|k| PARITY ^ k[0] ^ k[1])];
        for step in [0u32, 1, 63, 64, 1_000_003, u32::MAX] {
            for j in [0u32, 1, 15] {
                let (wide, narrow) =
                    (draws::<true>([step, j], &ks), draws::<false>([step, j], &ks));
                let words = threefry_lanes([step, j], &ks);
                for l in 0..LANES {
                    let want = threefry([step, j], keys[l]);
                    assert_eq!([words[0][l], words[1][l]], want);
                    assert_eq!(threefry_one([step, j], [ks[0][l], ks[1][l], ks[2][l]]), want);
                    let want = normals_f64(want).map(f64::to_bits);
                    for got in [wide, narrow] {
                        assert_eq!([got[0][l].to_bits(), got[1][l].to_bits()], want);
                    }
                }
            }
        }
        let mut all: Vec<[u32; 2]> = (0..4096u32).map(|k| threefry([k, 2], keys[0])).collect();
        for lo in [0u32, 1, 255, 256, 511, 0x5a82_7999, 0x5a82_7a00, 0xb504_f333, u32::MAX] {
            for q in 0..8u32 {
                all.push([lo, q << 29]);
                all.push([lo.wrapping_add(q << 8), (q << 29).wrapping_sub(256)]);
            }
        }
        for chunk in all.chunks_exact(LANES) {
            let r = [std::array::from_fn(|l| chunk[l][0]), std::array::from_fn(|l| chunk[l][1])];
            let got = normals(r);
            for l in 0..LANES {
                let want = normals_f64(chunk[l]);
                assert_eq!(
                    [got[0][l].to_bits(), got[1][l].to_bits()],
                    want.map(f64::to_bits),
                    "{:x?}",
                    chunk[l]
                );
            }
        }
    }
}
