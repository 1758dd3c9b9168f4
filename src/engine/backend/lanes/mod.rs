//! The CPU backend's kernel: [`LANES`] rings integrated side by side in a structure-of-arrays
//! layout, so that the inner loops run over rings and LLVM vectorizes them (AVX-512 or AVX2
//! chosen at run time).
//!
//! Every lane performs exactly the operations of the scalar reference
//! ([`crate::physics::integrate::integrate`] with [`crate::physics::model::ring::ring_rhs`] and
//! [`crate::physics::model::Rk4`]) in the same order, and Rust never contracts a multiply and an add into
//! an FMA on its own, so each lane's result is bit-for-bit the scalar one (a test checks this).

#![expect(
    clippy::needless_range_loop,
    reason = "indexed loops, comparable to the scalar reference and the shader they mirror"
)]

use crate::physics::model::{Coupling, DriveTable, Physical, RingParams};
use crate::physics::observables::{self, Observables, Sums};
use crate::physics::plan::{lock_in_table, step, window_start, Plan, Transient, DIVERGENCE_BOUND};
use crate::physics::settle::Settling;

mod noise;
use noise::LaneNoise;

/// `$body` for `$j` = 0, 1, …, `$n` − 1 (`$n` ≤ 16, a constant), written out without a loop.
/// LLVM fully unrolls the short loops over lanes before it vectorizes, and then vectorized the
/// loops over gyroscopes instead, with gathers, for N = 4 and N ≥ 6: their RK4 step ran at
/// 0.4–0.6 of N = 3's rate per gyroscope. Without a loop over j only the lanes are vectorized:
/// the step alone (one thread, AVX-512) became 1.2× (N = 4), 1.8× (N = 8) and 2.6× (N = 16)
/// faster. For N = 3 and 5 the loops are faster (by 13–17 %), so both kernels are kept
/// ([`Shape`], which also says why N = 2 is written out), each lane of either the scalar
/// reference's bits.
macro_rules! each_gyroscope {
    ($n:expr, $j:ident, $body:block) => {
        each_gyroscope!(@ $n, $j, $body, 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
    };
    (@ $n:expr, $j:ident, $body:block, $($k:literal)*) => {
        $(
            if $k < $n {
                let $j: usize = $k;
                $body
            }
        )*
    };
}

/// Rings per kernel call: one AVX-512 register of f64.
pub const LANES: usize = 8;
pub(super) type Lane = [f64; LANES];

pub(super) const ZERO: Lane = [0.0; LANES];

/// Coefficients of `LANES` rings of N gyroscopes: `damping[j][l]` is γ_j of ring l.
pub(super) struct LaneParams<const N: usize> {
    coupling: Coupling,
    damping: [Lane; N],
    /// −γ_j, the sense axis' first factor (`ring_rhs`'s `-damping[j] * vyj` negates γ before
    /// it multiplies, so the same bits; negated once here, not at every stage). Measured on
    /// AVX2 (AMD Zen 3): `bench` N = 3 1.18×, N = 16 1.07× the negation at every stage; on
    /// AVX-512 (Zen 4) the same within noise.
    neg_damping: [Lane; N],
    stiffness: [Lane; N],
    cubic: [Lane; N],
    force: [Lane; N],
    lambda: [Lane; N],
    coriolis: Lane,
    pub(super) h: Lane,
    /// Every gyroscope of every lane has its ring's first gyroscope's coefficients, bit for
    /// bit (no mass mismatch): a kernel may then read gyroscope 0's for all ([`Shape`]'s
    /// `UNIFORM`). Kept by [`LaneParams::set`], which changes a lane.
    uniform: bool,
}

/// State of `LANES` rings: `s[0]` = X, `s[1]` = X', `s[2]` = Y, `s[3]` = Y', each `[j][l]`.
pub(super) type State<const N: usize> = [[Lane; N]; 4];

impl<const N: usize> LaneParams<N> {
    pub(super) fn new(models: &[Physical], plan: &Plan) -> Self {
        let rings: Vec<RingParams<f64>> = models.iter().map(|m| m.ring()).collect();
        let per = |f: &dyn Fn(&RingParams<f64>, usize) -> f64| -> [Lane; N] {
            std::array::from_fn(|j| std::array::from_fn(|l| f(&rings[l], j)))
        };
        let mut p = LaneParams {
            coupling: rings[0].coupling,
            damping: per(&|r, j| r.damping[j]),
            neg_damping: per(&|r, j| -r.damping[j]),
            stiffness: per(&|r, j| r.stiffness[j]),
            cubic: per(&|r, j| r.cubic[j]),
            force: per(&|r, j| r.force[j]),
            lambda: per(&|r, j| r.lambda[j]),
            coriolis: std::array::from_fn(|l| rings[l].coriolis),
            h: std::array::from_fn(|l| step(&rings[l], plan)),
            uniform: false,
        };
        p.find_uniformity();
        p
    }

    /// [`LaneParams::uniform`] found from the coefficients.
    fn find_uniformity(&mut self) {
        let per_gyroscope = [
            &self.damping,
            &self.neg_damping,
            &self.stiffness,
            &self.cubic,
            &self.force,
            &self.lambda,
        ];
        self.uniform = per_gyroscope.iter().all(|c| {
            c.iter().all(|lane| lane.iter().zip(&c[0]).all(|(v, v0)| v.to_bits() == v0.to_bits()))
        });
    }
}

impl<const N: usize> LaneParams<N> {
    /// Put `model`'s ring into lane `l` (its size and topology those of the others).
    pub(super) fn set(&mut self, l: usize, model: &Physical, plan: &Plan) {
        let r: RingParams<f64> = model.ring();
        for j in 0..N {
            self.damping[j][l] = r.damping[j];
            self.neg_damping[j][l] = -r.damping[j];
            self.stiffness[j][l] = r.stiffness[j];
            self.cubic[j][l] = r.cubic[j];
            self.force[j][l] = r.force[j];
            self.lambda[j][l] = r.lambda[j];
        }
        self.coriolis[l] = r.coriolis;
        self.h[l] = step(&r, plan);
        self.find_uniformity();
    }
}

/// The residual of lane `l` over one period (`crate::physics::integrate::residual`, in its order).
#[inline(always)]
pub(super) fn residual<const N: usize>(now: &State<N>, start: &State<N>, l: usize) -> f64 {
    let mut r: f64 = 0.0;
    for a in [0, 2] {
        for j in 0..N {
            r = r.max((now[a][j][l] - start[a][j][l]).abs());
        }
    }
    r
}

/// `$body` for `$j` in 0..`$n`, a loop (the counterpart of [`each_gyroscope!`]).
macro_rules! loop_gyroscopes {
    ($n:expr, $j:ident, $body:block) => {
        for $j in 0..$n $body
    };
}

/// `$body` for every pair `$j` < `$k` of `$n` gyroscopes, written out ([`each_gyroscope`]; the
/// test on `$k` > `$j` folds away), in both kernels: loops over j and k that skip k ≤ j kept
/// their test and branch per pair (12 % of N = 16's samples on AVX2), and a loop over k from
/// j + 1 LLVM vectorized across pairs, with gathers (N = 16 0.93×). Written out, N = 16
/// measured 1.03× the loops on AVX2 (Zen 3), N = 3 … 12 the same within noise.
macro_rules! each_pair {
    ($n:expr, $j:ident, $k:ident, $body:block) => {
        each_gyroscope!($n, $j, {
            each_gyroscope!($n, $k, {
                if $k > $j $body
            });
        })
    };
}

/// The accelerations of every lane at one stage: `[0]` the drive axis', `[1]` the sense axis',
/// each `[j][l]`. (The stage's other derivatives are its state's velocities.)
type Accel<const N: usize> = [[Lane; N]; 2];

/// The work space of one RK4 step, kept across steps: the stage states s + t k of the second,
/// third and fourth stage (`states`; a fused step, see [`Shape`], writes only their velocities),
/// every stage's accelerations, and, in a fused step, the drive positions of the stage being
/// computed. With derivatives and stage states returned by value each stage copied whole states
/// (calls to memcpy: 23 % of N = 8's samples on AVX2) and zeroed them.
pub(super) struct Stages<const N: usize> {
    states: [State<N>; 3],
    accel: [Accel<N>; 4],
    positions: [Lane; N],
}

impl<const N: usize> Stages<N> {
    pub(super) fn new() -> Self {
        Stages { states: [[[ZERO; N]; 4]; 3], accel: [[[ZERO; N]; 2]; 4], positions: [ZERO; N] }
    }
}

/// The coupling stencil of a kernel (its const argument `C`): the one its parameters name,
/// chosen in the loop over lanes, where LLVM takes the choice out of the loops; or one fixed at
/// compile time, for the written-out kernel, which has no loop to take it out of (a branch per
/// gyroscope and stage: with it fixed N = 6 and 16 ran 1.17× and N = 8 and 12 1.1× faster on
/// an AMD EPYC Zen 4 with AVX-512, best of eight; the loops' N = 3 0.9×, so they keep the
/// choice).
const STENCIL_OF_PARAMS: u8 = 0;
const STENCIL_BIDIRECTIONAL: u8 = 1;
const STENCIL_UNIDIRECTIONAL: u8 = 2;

/// The lane kernel, its loops over gyroscopes made by `$each`: `$accel`, the accelerations of
/// `ring_rhs` for every lane at the state `s` itself or, `STAGED`, at the stage state s + t k
/// (`Rk4::step`'s a + t b), and `$step`, one RK4 step (`Rk4::step`), `FUSED` or not (see
/// [`Shape`]), its coupling stencil `C` (`STENCIL_OF_PARAMS` and the others). With `NOISY` the
/// sense-axis forcing `noise` of the stage (start, middle, end of the step) is added as
/// `ring_rhs` adds it, without it there is no addition at all (not even of a zero). Keep in
/// sync with `ring_rhs` in src/physics/model/ring.rs and `Rk4::step` in src/physics/model/rk4.rs.
macro_rules! lane_kernel {
    ($each:ident, $accel:ident, $step:ident) => {
        /// The accelerations at `s` or, `STAGED`, at s + t k, k the derivative whose
        /// velocities are `at`'s and accelerations `a`; the stage state's velocities go to
        /// `stage[1]` and `stage[3]`, its drive positions to `x_at`.
        #[inline(always)]
        #[expect(clippy::too_many_arguments, reason = "the stage's inputs and outputs")]
        fn $accel<
            const N: usize,
            const NOISY: bool,
            const STAGED: bool,
            const C: u8,
            const U: bool,
        >(
            p: &LaneParams<N>,
            s: &State<N>,
            (t, at, a): (&Lane, &State<N>, &Accel<N>),
            drive: f64,
            noise: &[Lane; N],
            x_at: &mut [Lane; N],
            stage: &mut State<N>,
            out: &mut Accel<N>,
        ) {
            if STAGED {
                $each!(N, j, {
                    for l in 0..LANES {
                        x_at[j][l] = s[0][j][l] + t[l] * at[1][j][l];
                    }
                });
            }
            let x = if STAGED { &*x_at } else { &s[0] };
            $each!(N, j, {
                let next = if j + 1 == N { 0 } else { j + 1 };
                let prev = if j == 0 { N - 1 } else { j - 1 };
                // The gyroscope whose coefficients are read: j's own, or with `U` (uniform
                // rings, [`LaneParams::uniform`]) the first's, the same bits.
                let g = if U { 0 } else { j };
                for l in 0..LANES {
                    let (vx, y, vy) = if STAGED {
                        let vx = s[1][j][l] + t[l] * a[0][j][l];
                        let vy = s[3][j][l] + t[l] * a[1][j][l];
                        stage[1][j][l] = vx;
                        stage[3][j][l] = vy;
                        (vx, s[2][j][l] + t[l] * at[3][j][l], vy)
                    } else {
                        (s[1][j][l], s[2][j][l], s[3][j][l])
                    };
                    let bidirectional = match C {
                        STENCIL_OF_PARAMS => p.coupling == Coupling::Bidirectional,
                        c => c == STENCIL_BIDIRECTIONAL,
                    };
                    let stencil = if bidirectional {
                        x[next][l] - x[j][l] - x[j][l] + x[prev][l]
                    } else {
                        x[prev][l] - x[j][l]
                    };
                    out[0][j][l] = p.force[g][l] * drive
                        - p.damping[g][l] * vx
                        - p.stiffness[g][l] * x[j][l]
                        - p.cubic[g][l] * x[j][l] * x[j][l] * x[j][l]
                        + p.coriolis[l] * vy
                        + p.lambda[g][l] * stencil;
                    let ay = p.neg_damping[g][l] * vy
                        - p.stiffness[g][l] * y
                        - p.cubic[g][l] * y * y * y
                        - p.coriolis[l] * vx;
                    out[1][j][l] = if NOISY { ay + noise[j][l] } else { ay };
                }
            });
        }

        #[inline(always)]
        fn $step<
            const N: usize,
            const NOISY: bool,
            const WIDE: bool,
            const C: u8,
            const U: bool,
        >(
            p: &LaneParams<N>,
            s: &mut State<N>,
            drive: [f64; 3],
            noise: &[[Lane; N]; 3],
            half: &Lane,
            sixth: &Lane,
            w: &mut Stages<N>,
        ) {
            let [s2, s3, s4] = &mut w.states;
            let [a1, a2, a3, a4] = &mut w.accel;
            let x_at = &mut w.positions;
            // At s itself (not `STAGED`: the stage inputs, `x_at` and the stage state passed
            // are neither read nor written, here and in the split step below).
            $accel::<N, NOISY, false, C, U>(p, s, (half, s, a2), drive[0], &noise[0], x_at, s2, a1);
            if Shape::<N, WIDE>::FUSED {
                // Each stage state computed where its accelerations are; only its velocities
                // stored.
                let f = (drive[1], &noise[1]);
                $accel::<N, NOISY, true, C, U>(p, s, (half, s, a1), f.0, f.1, x_at, s2, a2);
                $accel::<N, NOISY, true, C, U>(p, s, (half, s2, a2), f.0, f.1, x_at, s3, a3);
                let e = (drive[2], &noise[2]);
                $accel::<N, NOISY, true, C, U>(p, s, (&p.h, s3, a3), e.0, e.1, x_at, s4, a4);
            } else {
                // Each stage state written whole by one loop, its accelerations by the next.
                // (A macro, not a closure: nothing may end up outside the target-feature
                // function uninlined.)
                macro_rules! stage {
                    ($t:expr, $at:expr, $a:expr, $out:expr) => {{
                        let (t, at, a, out): (&Lane, &State<N>, &Accel<N>, &mut State<N>) =
                            ($t, $at, $a, $out);
                        $each!(N, j, {
                            for l in 0..LANES {
                                out[0][j][l] = s[0][j][l] + t[l] * at[1][j][l];
                                out[1][j][l] = s[1][j][l] + t[l] * a[0][j][l];
                                out[2][j][l] = s[2][j][l] + t[l] * at[3][j][l];
                                out[3][j][l] = s[3][j][l] + t[l] * a[1][j][l];
                            }
                        });
                    }};
                }
                let (f, e) = ((drive[1], &noise[1]), (drive[2], &noise[2]));
                stage!(half, s, a1, s2);
                $accel::<N, NOISY, false, C, U>(p, s2, (half, s, a1), f.0, f.1, x_at, s3, a2);
                stage!(half, s2, a2, s3);
                $accel::<N, NOISY, false, C, U>(p, s3, (half, s, a1), f.0, f.1, x_at, s4, a3);
                stage!(&p.h, s3, a3, s4);
                $accel::<N, NOISY, false, C, U>(p, s4, (half, s, a1), e.0, e.1, x_at, s2, a4);
            }
            // k1 + 2 (k2 + k3) + k4 of each component; the positions' k are the stage states'
            // velocities, so they are summed before the velocities change.
            $each!(N, j, {
                for l in 0..LANES {
                    s[0][j][l] +=
                        sixth[l] * (s[1][j][l] + 2.0 * (s2[1][j][l] + s3[1][j][l]) + s4[1][j][l]);
                    s[2][j][l] +=
                        sixth[l] * (s[3][j][l] + 2.0 * (s2[3][j][l] + s3[3][j][l]) + s4[3][j][l]);
                    s[1][j][l] +=
                        sixth[l] * (a1[0][j][l] + 2.0 * (a2[0][j][l] + a3[0][j][l]) + a4[0][j][l]);
                    s[3][j][l] +=
                        sixth[l] * (a1[1][j][l] + 2.0 * (a2[1][j][l] + a3[1][j][l]) + a4[1][j][l]);
                }
            });
        }
    };
}

lane_kernel!(loop_gyroscopes, accel_loops, rk4_step_loops);
lane_kernel!(each_gyroscope, accel_written, rk4_step_written);

/// One RK4 step of every lane, in the kernel shape [`Shape`] gives rings of N on this build
/// target, every shape the same operations in the same order. `WIDE`: compiled for AVX-512
/// (see `crate::physics::simd::by_cpu_features`). Keep in sync with `Rk4::step` in src/physics/model/rk4.rs.
#[inline(always)]
pub(super) fn rk4_step<const N: usize, const WIDE: bool>(
    p: &LaneParams<N>,
    s: &mut State<N>,
    drive: [f64; 3],
    half: &Lane,
    sixth: &Lane,
    w: &mut Stages<N>,
) {
    rk4_step_forced::<N, false, WIDE>(p, s, drive, &[[ZERO; N]; 3], half, sixth, w)
}

/// [`rk4_step`] with the sense-axis noise `noise` when `NOISY` ([`noise::LaneNoise`]).
#[inline(always)]
fn rk4_step_forced<const N: usize, const NOISY: bool, const WIDE: bool>(
    p: &LaneParams<N>,
    s: &mut State<N>,
    drive: [f64; 3],
    noise: &[[Lane; N]; 3],
    half: &Lane,
    sixth: &Lane,
    w: &mut Stages<N>,
) {
    match (Shape::<N, WIDE>::WRITTEN, p.coupling) {
        (true, Coupling::Bidirectional) => {
            rk4_step_written::<N, NOISY, WIDE, STENCIL_BIDIRECTIONAL, false>(
                p, s, drive, noise, half, sixth, w,
            )
        }
        (true, Coupling::Unidirectional) => {
            rk4_step_written::<N, NOISY, WIDE, STENCIL_UNIDIRECTIONAL, false>(
                p, s, drive, noise, half, sixth, w,
            )
        }
        (false, _) if Shape::<N, WIDE>::UNIFORM && p.uniform => {
            rk4_step_loops::<N, NOISY, WIDE, STENCIL_OF_PARAMS, true>(
                p, s, drive, noise, half, sixth, w,
            )
        }
        (false, _) => rk4_step_loops::<N, NOISY, WIDE, STENCIL_OF_PARAMS, false>(
            p, s, drive, noise, half, sixth, w,
        ),
    }
}

/// The kernel's shape for rings of N, constants of each monomorphized kernel.
///
/// `WRITTEN`: its loops over gyroscopes written out. For N = 2 on both targets: with the
/// loops LLVM left the loop over lanes of the accelerations at the step's start scalar (41 %
/// of the samples on AVX-512, 30 % on AVX2); written out, N = 2 ran 2.2× faster on AVX-512
/// and 1.2× on AVX2 (one thread, AMD EPYC Zen 4, best of eight). Compiled for AVX-512
/// (`WIDE`, 32 registers of 8 lanes), for N = 4 and N ≥ 6 ([`each_gyroscope!`] says why,
/// measured on an Intel Xeon); compiled for AVX2 (16 registers of 4 lanes) for N = 4 only
/// otherwise: on an AMD EPYC (Zen 3) the written-out kernel there measured 1.15× faster for
/// N = 4 and slower for N ≥ 6 (0.6–0.8× for N = 6, 8, 12, 16) than the loops. (One kernel
/// choosing per loop with this constant was as slow as the loops for N = 12 and 16 on
/// AVX-512, though the dead branches fold away: so two kernels, expanded from one source by
/// `lane_kernel!`.)
///
/// `FUSED`: each stage state computed inside its acceleration loop, only its velocities stored
/// (else one loop writes the whole stage state and the next reads it back, about one load per
/// arithmetic operation). On AVX2 for N ≤ 4: on the AMD EPYC (Zen 3) N = 3 measured 1.28×
/// faster (best of twelve runs), N = 2 and 4 the same within the machine's noise; for N ≥ 5
/// LLVM makes scalar code of the fused loops (0.5–0.8× for N = 5 … 16, loops written out or
/// not). Not on AVX-512: on an AMD EPYC (Zen 4) fused N = 3 and 4 measured 0.95× the split
/// step, N = 2 (written out) the same, N = 6 … 16 (written out) 0.8–1.0× (best of six to ten).
///
/// `UNIFORM`: for rings whose gyroscopes all have the same coefficients
/// ([`LaneParams::uniform`]: no mass mismatch) the loops read the first gyroscope's: the
/// coefficients the step touches shrink from 6 N lanes to 6 (6 kB to 0.4 kB for N = 16, beside
/// the step's 24 N lanes of state and stages in a 32 kB L1 cache). On AVX2 from N = 11
/// ([`UNIFORM_FROM`]): on an AMD EPYC (Zen 3), `bench` N = 11 … 16 measured 1.04–1.19× at
/// best (one to four rounds of six to ten runs per size, alternating; medians 0.94–1.17×),
/// N = 10 0.99×, N = 3 and 5 1.0–1.04× at best but 0.94–1.03× in the medians, N = 6 and 8
/// 0.93–0.98× (medians 0.86–0.98×; docs/performance.md, "Uniform rings on AVX2"). Not on AVX-512, where it
/// was not measured (and N ≥ 6 is written out).
struct Shape<const N: usize, const WIDE: bool>;

impl<const N: usize, const WIDE: bool> Shape<N, WIDE> {
    const WRITTEN: bool = N == 2 || N == 4 || (WIDE && N >= 6);
    const FUSED: bool = !WIDE && N <= 4;
    const UNIFORM: bool = !WIDE && N >= UNIFORM_FROM;
}

/// The smallest ring size of [`Shape`]'s `UNIFORM` kernel on AVX2.
const UNIFORM_FROM: usize = 11;

mod sums;
use sums::LaneSums;

/// Lanes whose state left the bound or stopped being finite; such a lane is frozen at zero
/// (its row reports `diverged`), so that it cannot slow the others with NaN arithmetic.
/// `period` is the number of periods integrated so far, recorded for a lane found diverged.
fn check<const N: usize>(s: &mut State<N>, diverged: &mut [Option<u64>; LANES], period: u64) {
    for l in 0..LANES {
        let bad = s.iter().flatten().any(|v| !v[l].is_finite() || v[l].abs() > DIVERGENCE_BOUND);
        if diverged[l].is_none() && bad {
            diverged[l] = Some(period);
            s.iter_mut().flatten().for_each(|v| v[l] = 0.0);
        }
    }
}

/// Ring sizes with a compiled lane kernel (all within the pair-by-pair sums of `LaneSums`);
/// other sizes run ring by ring on the scalar reference.
pub fn has_kernel(n: usize) -> bool {
    (2..=16).contains(&n)
}

/// Whether [`integrate_lanes`] runs `models` in the lane kernel: a compiled ring size, and all
/// noiseless or all noisy (the backend groups rings so). Otherwise each runs on the scalar
/// reference.
pub fn in_lanes(models: &[Physical]) -> bool {
    let noisy = models[0].noise_d != 0.0;
    has_kernel(models[0].n) && models.iter().all(|m| (m.noise_d != 0.0) == noisy)
}

/// Integrate up to [`LANES`] rings of the same size and topology from their dimensionless
/// initial states through a fixed transient and the measurement; returns one [`Observables`]
/// per model.
pub fn integrate_lanes(models: &[Physical], plan: &Plan, states: &[Vec<f64>]) -> Vec<Observables> {
    macro_rules! dispatch {
        ($noisy:ident; $($n:literal)*) => {
            match models[0].n {
                $($n if $noisy => return by_target::<$n, true>(models, plan, states),)*
                $($n => return by_target::<$n, false>(models, plan, states),)*
                _ => {}
            }
        };
    }
    if in_lanes(models) {
        let noisy = models[0].noise_d != 0.0;
        dispatch!(noisy; 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16);
    }
    models
        .iter()
        .zip(states)
        .map(|(m, s)| crate::physics::integrate::integrate::<f64>(m, plan, s))
        .collect()
}

crate::physics::simd::by_cpu_features! {
    fn by_target<const N: usize, const NOISY: bool>(
        models: &[Physical],
        plan: &Plan,
        states: &[Vec<f64>],
    ) -> Vec<Observables> => integrate_generic + true / false
}

/// The sense-axis forcing of step `k`: drawn from `noise` in a `NOISY` kernel, else
/// `unforced` (which the noiseless kernel never reads).
#[inline(always)]
fn forcing_of<'a, const N: usize, const NOISY: bool, const WIDE: bool>(
    noise: &'a mut Option<LaneNoise<N>>,
    k: u64,
    unforced: &'a [[Lane; N]; 3],
) -> &'a [[Lane; N]; 3] {
    match noise {
        Some(x) if NOISY => {
            x.advance::<WIDE>(k);
            &x.forcing
        }
        _ => unforced,
    }
}

/// The kernel itself, inlined into each target-feature variant of `by_target` (`WIDE` for
/// AVX-512, see [`Shape`]).
#[inline(always)]
fn integrate_generic<const N: usize, const NOISY: bool, const WIDE: bool>(
    models: &[Physical],
    plan: &Plan,
    states: &[Vec<f64>],
) -> Vec<Observables> {
    assert!(plan.transient == Transient::Fixed, "an adaptive transient runs in transit.rs");
    let used = models.len();
    assert!((1..=LANES).contains(&used) && states.len() == used && models[0].n == N);
    // Unused lanes repeat the last ring; their results are dropped.
    let lane_models: Vec<Physical> = (0..LANES).map(|l| models[l.min(used - 1)].clone()).collect();
    let p = LaneParams::<N>::new(&lane_models, plan);
    let mut s: State<N> = std::array::from_fn(|a| {
        std::array::from_fn(|j| std::array::from_fn(|l| states[l.min(used - 1)][a * N + j]))
    });
    let half = p.h.map(|h| h * 0.5);
    let sixth = p.h.map(|h| h / 6.0);
    let mut noise = NOISY.then(|| LaneNoise::<N>::new(&lane_models, plan));
    let unforced = [[ZERO; N]; 3];
    let mut stages = Stages::new();
    let period = plan.steps_per_period as u64;
    let drive = DriveTable::<f64>::new(period as usize);
    let lock_in = lock_in_table(plan.steps_per_period);
    let mut diverged = [None; LANES];
    let mut k: u64 = 0;
    // RK4 step k of every lane, with the noise of step k in a noisy kernel.
    macro_rules! step {
        () => {{
            let (forcing, at) =
                (forcing_of::<N, NOISY, WIDE>(&mut noise, k, &unforced), drive.at_step(k));
            rk4_step_forced::<N, NOISY, WIDE>(&p, &mut s, at, forcing, &half, &sixth, &mut stages);
            k += 1;
        }};
    }
    // A fixed transient, each lane judged as the scalar reference judges it.
    let mut settling: Vec<Settling> = (0..LANES).map(|_| Settling::new(plan)).collect();
    let mut start = s;
    for t in 0..plan.transient_periods {
        for _ in 0..period {
            step!();
        }
        check(&mut s, &mut diverged, t + 1);
        for (l, tracker) in settling.iter_mut().enumerate() {
            tracker.period(residual(&s, &start, l));
        }
        start = s;
    }
    let mut windows: Vec<LaneSums<N>> = (0..plan.windows).map(|_| LaneSums::new()).collect();
    let mut period_start = s;
    let mut w = 0;
    for m in 0..plan.measure_periods {
        if m == window_start(plan, w as u64 + 1) {
            w += 1;
        }
        let sums = &mut windows[w];
        if m > 0 {
            sums.add_period(&s, &period_start);
            period_start = s;
        }
        for i in 0..period as usize {
            let (sin, cos) = lock_in[i];
            sums.add::<WIDE>(&s, sin, cos);
            step!();
        }
        check(&mut s, &mut diverged, plan.transient_periods + m + 1);
    }
    windows[w].add_period(&s, &period_start);
    (0..used)
        .map(|l| {
            if let Some(period) = diverged[l] {
                observables::diverged(N, period)
            } else {
                let end = (0..4 * N).map(|i| s[i / N][i % N][l]).collect();
                let sums: Vec<Sums> = windows.iter().map(|w| w.lane(l)).collect();
                Observables {
                    transient_periods: plan.transient_periods,
                    settled: settling[l].settled(),
                    ..observables::finish(&sums, &models[l].scales(), end)
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests;
