//! The running sums of one measurement window, and the per-gyroscope ones declared once.
//!
//! [`running_sums!`] below is the one list of the sums every gyroscope accumulates per sample:
//! each with what one sample adds, in Rust (over the drive displacement `x`, the sense
//! displacement `y` and the drive phase `sin`, `cos`) and in WGSL (`{x}`, `{y}`, `sn`, `cs`).
//! The scalar reference ([`Sums::add`]), the lane kernel (`LaneSums` in
//! src/engine/backend/lanes/) and the shader generator (src/engine/backend/gpu/wgsl.rs) all expand it;
//! the GPU buffer layout counts it. Keep the two forms of each line the same arithmetic.

use crate::physics::model::Real;

macro_rules! running_sums {
    (|$x:ident, $y:ident, $sin:ident, $cos:ident| $($(#[doc = $doc:literal])* $name:ident = $rust:expr, $wgsl:literal;)*) => {
        /// A per-gyroscope running sum: its index in [`Sums::per`].
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum Sum {
            $($(#[doc = $doc])* $name,)*
        }

        /// The per-gyroscope running sums, in the order of [`Sum`].
        pub const PER_GYROSCOPE: [Sum; [$(Sum::$name),*].len()] = [$(Sum::$name),*];

        /// What one sample adds to each per-gyroscope sum, in WGSL (see the module docs).
        pub const WGSL: [&str; PER_GYROSCOPE.len()] = [$($wgsl),*];

        /// What one sample adds to each per-gyroscope sum: drive displacement, sense
        /// displacement, sin θ and cos θ of the drive phase.
        #[inline(always)]
        pub fn terms($x: f64, $y: f64, $sin: f64, $cos: f64) -> [f64; PER_GYROSCOPE.len()] {
            let _ = ($x, $y, $sin, $cos);
            [$($rust),*]
        }
    };
}

running_sums! {
    |x, y, sin, cos|
    /// Σ X_j.
    X = x, "{x}";
    /// Σ X_j².
    X2 = x * x, "{x} * {x}";
    /// Σ X_j sin θ.
    XSin = x * sin, "{x} * sn";
    /// Σ X_j cos θ.
    XCos = x * cos, "{x} * cs";
    /// Σ Y_j sin θ.
    YSin = y * sin, "{y} * sn";
    /// Σ Y_j cos θ.
    YCos = y * cos, "{y} * cs";
}

/// Largest ring whose pair sums are kept pair by pair ([`Sums::diff2`], N(N − 1)/2 of them);
/// a larger ring keeps each gyroscope's departure from the ring's mean, folded onto the phase
/// of the period ([`Sums::fold`], N · steps_per_period), which costs O(N) per sample (see
/// [`PairSquares`]).
pub const PAIRWISE_MAX: usize = 16;

/// Running sums of one measurement window (dimensionless state, f64).
#[derive(Clone, Debug, PartialEq)]
pub struct Sums {
    pub n: usize,
    /// Number of samples.
    pub count: u64,
    /// Sum `k` of [`PER_GYROSCOPE`] for every gyroscope: `per[k][j]`.
    pub per: [Vec<f64>; PER_GYROSCOPE.len()],
    /// N ≤ [`PAIRWISE_MAX`]: Σ (X_j − X_k)² for every pair j < k, in the order of [`pairs`];
    /// empty for a larger ring.
    pub diff2: Vec<f64>,
    /// N > [`PAIRWISE_MAX`]: Σ U_j of the samples at step `s` of their period, at
    /// `fold[j · steps_per_period + s]`, where U_j = X_j − (Σ_k X_k)/N is gyroscope j's
    /// departure from the ring's mean; empty for a smaller ring.
    pub fold: Vec<f64>,
    /// N > [`PAIRWISE_MAX`]: Σ U_j² of every gyroscope; empty for a smaller ring.
    pub u2: Vec<f64>,
    /// Largest change of any X_j or Y_j over one drive period, between consecutive period
    /// starts (0 for a motion periodic at the drive period).
    pub period_diff: f64,
}

/// The pairs j < k in the order `Sums::diff2` stores them.
pub fn pairs(n: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..n).flat_map(move |j| (j + 1..n).map(move |k| (j, k)))
}

/// The index of pair j < k in the order of [`pairs`].
pub fn pair_index(n: usize, j: usize, k: usize) -> usize {
    j * (2 * n - j - 1) / 2 + (k - j - 1)
}

impl Sums {
    /// Empty sums of a ring of `n` sampled `steps_per_period` times a period.
    pub fn new(n: usize, steps_per_period: u32) -> Self {
        let folded = n > PAIRWISE_MAX;
        Sums {
            n,
            count: 0,
            per: std::array::from_fn(|_| vec![0.0; n]),
            diff2: if folded { Vec::new() } else { vec![0.0; n * (n - 1) / 2] },
            fold: if folded { vec![0.0; n * steps_per_period as usize] } else { Vec::new() },
            u2: if folded { vec![0.0; n] } else { Vec::new() },
            period_diff: 0.0,
        }
    }

    /// Sum `sum` of every gyroscope.
    pub fn of(&self, sum: Sum) -> &[f64] {
        &self.per[sum as usize]
    }

    /// Compare the state `now` (`[X, X', Y, Y']`) with `then`, one drive period earlier.
    pub fn add_period<T: Real>(&mut self, now: &[T], then: &[T]) {
        let n = self.n;
        for i in (0..n).chain(2 * n..3 * n) {
            self.period_diff = self.period_diff.max((now[i].to_f64() - then[i].to_f64()).abs());
        }
    }

    /// Add one sample: drive axes `x`, sense axes `y`, drive phase sin θ and cos θ, taken at
    /// step `phase` of its period.
    #[inline]
    pub fn add(&mut self, x: &[f64], y: &[f64], sin: f64, cos: f64, phase: usize) {
        let n = self.n;
        self.count += 1;
        for j in 0..n {
            for (sum, t) in self.per.iter_mut().zip(terms(x[j], y[j], sin, cos)) {
                sum[j] += t;
            }
        }
        if n > PAIRWISE_MAX {
            // Keep in sync with the folded `ACC_ADD` of src/engine/backend/gpu/wgsl.rs.
            let p = self.fold.len() / n;
            let mut total = 0.0;
            for &xj in x {
                total += xj;
            }
            let mean = total / n as f64;
            for (j, &xj) in x.iter().enumerate() {
                let u = xj - mean;
                self.fold[j * p + phase] += u;
                self.u2[j] += u * u;
            }
            return;
        }
        let mut pair = 0;
        for j in 0..n {
            for k in j + 1..n {
                let d = x[j] - x[k];
                self.diff2[pair] += d * d;
                pair += 1;
            }
        }
    }

    /// Element-wise sum of two halves.
    pub fn merged(&self, other: &Sums) -> Sums {
        let add = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p + q).collect::<Vec<_>>();
        Sums {
            n: self.n,
            count: self.count + other.count,
            per: std::array::from_fn(|k| add(&self.per[k], &other.per[k])),
            diff2: add(&self.diff2, &other.diff2),
            fold: add(&self.fold, &other.fold),
            u2: add(&self.u2, &other.u2),
            period_diff: self.period_diff.max(other.period_diff),
        }
    }

    /// Σ (X_j − X_k)² over the samples, for every pair j < k: [`PairSquares::of`].
    pub fn pair_squares(&self) -> PairSquares<'_> {
        PairSquares::new(self)
    }
}

/// Σ (X_j − X_k)² of one window for any pair: kept pair by pair for N ≤ [`PAIRWISE_MAX`];
/// from the folded sums for a larger ring, in O(N) per sample, as follows.
///
/// X_j − X_k = U_j − U_k, the ring's mean cancelling. Write each U_j = p_j + a_j, with p_j its
/// mean at each step of the period over the window (the fold divided by the M periods) and
/// a_j the rest, aperiodic. Then Σ (X_j − X_k)² = Σ_s M (p_j − p_k)² + ‖a_j − a_k‖², the first
/// term exact from the folds; each R_j = ‖a_j‖² = Σ U_j² − Σ_s M p_j² is exact, and since
/// Σ_j a_j = 0 the total over pairs Σ_{j<k} ‖a_j − a_k‖² = N Σ_j R_j is too. The aperiodic
/// part of one pair, which lies between (√R_j − √R_k)² and (√R_j + √R_k)², is taken as
/// N/(N − 1) (R_j + R_k) (the value for aperiodic parts unrelated to each other, which gives
/// that total) brought into that interval. So the result is exact for a motion locked to the
/// drive period (every a_j = 0), exact for gyroscopes that move alike whatever the motion
/// (every U_j periodic), and otherwise within 4√(R_j R_k) of the true value.
///
/// Round-off: the U_j of a synchronized ring are as small as its spread, so its sums carry no
/// cancellation of the amplitude (in f32 on the GPU too); R_j is a difference of two sums of
/// U_j², of order 1e-16 of Σ U_j² where the motion is locked.
pub struct PairSquares<'a> {
    sums: &'a Sums,
    /// Samples per period and periods (M) in the window.
    p: usize,
    periods: f64,
    /// R_j, √R_j, and the factor on R_j + R_k.
    rest: Vec<f64>,
    root: Vec<f64>,
    kappa: f64,
}

impl<'a> PairSquares<'a> {
    fn new(sums: &'a Sums) -> Self {
        let n = sums.n;
        if sums.fold.is_empty() {
            let (rest, root) = (Vec::new(), Vec::new());
            return PairSquares { sums, p: 0, periods: 0.0, rest, root, kappa: 0.0 };
        }
        let p = sums.fold.len() / n;
        let periods = sums.count as f64 / p as f64;
        let rest: Vec<f64> = (0..n)
            .map(|j| {
                let fold = &sums.fold[j * p..(j + 1) * p];
                let periodic = fold.iter().map(|f| f * f).sum::<f64>() / periods;
                (sums.u2[j] - periodic).max(0.0)
            })
            .collect();
        let root = rest.iter().map(|r| r.sqrt()).collect();
        PairSquares { sums, p, periods, rest, root, kappa: n as f64 / (n - 1) as f64 }
    }

    /// Σ (X_j − X_k)² of the pair j < k (`pair`: its index in the order of [`pairs`]).
    pub fn of(&self, j: usize, k: usize, pair: usize) -> f64 {
        if self.p == 0 {
            return self.sums.diff2[pair];
        }
        let (p, fold) = (self.p, &self.sums.fold);
        let (a, b) = (&fold[j * p..(j + 1) * p], &fold[k * p..(k + 1) * p]);
        let periodic = distance2(a, b) / self.periods;
        let (rj, rk) = (self.rest[j], self.rest[k]);
        let (sj, sk) = (self.root[j], self.root[k]);
        let (low, high) = ((sj - sk) * (sj - sk), (sj + sk) * (sj + sk));
        periodic + (self.kappa * (rj + rk)).clamp(low, high)
    }
}

/// Σ (a_i − b_i)², in eight interleaved partial sums (so that the compiler may vectorize it;
/// the order is fixed, the same on every machine).
fn distance2(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (u, v) in ca.zip(cb) {
        for i in 0..8 {
            let d = u[i] - v[i];
            acc[i] += d * d;
        }
    }
    for (i, (u, v)) in ra.iter().zip(rb).enumerate() {
        acc[i] += (u - v) * (u - v);
    }
    acc.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u32 = 16;

    /// Sums of `n` gyroscopes over `periods` periods of P samples, `x(j, t)` at sample t, and
    /// the brute-force Σ (X_j − X_k)² of every pair.
    fn sampled(n: usize, periods: usize, x: impl Fn(usize, usize) -> f64) -> (Sums, Vec<f64>) {
        let mut s = Sums::new(n, P);
        let mut exact = vec![0.0; n * (n - 1) / 2];
        for t in 0..periods * P as usize {
            let xs: Vec<f64> = (0..n).map(|j| x(j, t)).collect();
            let th = 2.0 * std::f64::consts::PI * (t % P as usize) as f64 / P as f64;
            s.add(&xs, &vec![0.0; n], th.sin(), th.cos(), t % P as usize);
            for (p, (j, k)) in pairs(n).enumerate() {
                exact[p] += (xs[j] - xs[k]).powi(2);
            }
        }
        (s, exact)
    }

    fn phase(t: usize) -> f64 {
        2.0 * std::f64::consts::PI * (t % P as usize) as f64 / P as f64
    }

    /// Periodic waveforms, each gyroscope its own (mean, harmonics): the folded form gives
    /// every pair's sum to round-off.
    #[test]
    fn folded_pairs_are_exact_for_periodic_motion() {
        let n = 20;
        assert!(n > PAIRWISE_MAX);
        let wave = |j: usize, t: usize| {
            let (f, th) = (j as f64, phase(t));
            0.1 * f + (th + 0.3 * f).sin() + 0.05 * f * (2.0 * th).cos() + 0.01 * (3.0 * th).sin()
        };
        let (s, exact) = sampled(n, 7, wave);
        assert!(s.diff2.is_empty() && s.fold.len() == n * P as usize);
        let squares = s.pair_squares();
        for (p, (j, k)) in pairs(n).enumerate() {
            let got = squares.of(j, k, p);
            assert!(
                (got - exact[p]).abs() <= 1e-11 * exact[p].max(1.0),
                "{j} {k}: {got} {}",
                exact[p]
            );
        }
    }

    /// The same aperiodic motion (an incommensurate tone) in every gyroscope on top of
    /// different periodic parts: the aperiodic parts cancel in every pair, and the form sees it.
    #[test]
    fn folded_pairs_are_exact_when_every_gyroscope_moves_alike() {
        let n = 24;
        let common = |t: usize| 0.7 * (t as f64 * 0.1234).sin();
        let (s, exact) = sampled(n, 9, |j, t| common(t) + (1.0 + 0.02 * j as f64) * phase(t).sin());
        let squares = s.pair_squares();
        for (p, (j, k)) in pairs(n).enumerate() {
            let got = squares.of(j, k, p);
            assert!(
                (got - exact[p]).abs() <= 1e-9 * exact[p].max(1e-3),
                "{j} {k}: {got} {}",
                exact[p]
            );
        }
    }

    /// Unrelated aperiodic motions in two gyroscopes of three: each pair within its stated
    /// bound 4√(R_j R_k).
    #[test]
    fn folded_pairs_keep_their_bound() {
        let n = 17;
        let tone = |j: usize, t: usize| (t as f64 * (0.05 + 0.013 * j as f64)).sin();
        let (s, exact) = sampled(n, 11, |j, t| phase(t).sin() + 0.2 * (j % 3) as f64 * tone(j, t));
        assert!(s.u2.iter().all(|&v| v > 0.0));
        let squares = s.pair_squares();
        let (mut total, mut exact_total) = (0.0, 0.0);
        for (p, (j, k)) in pairs(n).enumerate() {
            let got = squares.of(j, k, p);
            let bound = 4.0 * (squares.rest[j] * squares.rest[k]).sqrt();
            assert!(
                (got - exact[p]).abs() <= bound + 1e-9,
                "{j} {k}: {got} {} ± {bound}",
                exact[p]
            );
            total += got;
            exact_total += exact[p];
        }
        // The tones are nearly unrelated over the window: the total is close to exact.
        assert!((total - exact_total).abs() <= 0.05 * exact_total, "{total} {exact_total}");
    }

    #[test]
    fn pair_index_follows_pairs() {
        for n in [2, 3, 7, 40] {
            for (p, (j, k)) in pairs(n).enumerate() {
                assert_eq!(pair_index(n, j, k), p);
            }
        }
    }
}

#[cfg(test)]
mod round_off {
    use super::*;

    /// A synchronized ring whose gyroscopes differ by 1e-9 of the amplitude: the folded form
    /// resolves that spread (its sums hold the departures, not the amplitude).
    #[test]
    fn folded_pairs_resolve_a_tiny_spread() {
        let (n, p) = (32, 64);
        let mut s = Sums::new(n, p);
        let mut exact = vec![0.0; n * (n - 1) / 2];
        for t in 0..40 * p as usize {
            let th = 2.0 * std::f64::consts::PI * (t % p as usize) as f64 / p as f64;
            let xs: Vec<f64> = (0..n)
                .map(|j| 3.0 * (th + 1e-9 * j as f64).sin() + 1e-9 * (t as f64).cos())
                .collect();
            s.add(&xs, &vec![0.0; n], th.sin(), th.cos(), t % p as usize);
            for (q, (j, k)) in pairs(n).enumerate() {
                exact[q] += (xs[j] - xs[k]).powi(2);
            }
        }
        let squares = s.pair_squares();
        for (q, (j, k)) in pairs(n).enumerate() {
            let (got, want) = (squares.of(j, k, q).sqrt(), exact[q].sqrt());
            assert!((got - want).abs() <= 1e-3 * want, "{j} {k}: {got:e} against {want:e}");
        }
    }
}
