//! The running sums of one measurement window, and the per-gyroscope ones declared once.
//!
//! [`running_sums!`] below is the one list of the sums every gyroscope accumulates per sample:
//! each with what one sample adds, in Rust (over the drive displacement `x`, the sense
//! displacement `y` and the drive phase `sin`, `cos`) and in WGSL (`{x}`, `{y}`, `sn`, `cs`).
//! The scalar reference ([`Sums::add`]), the lane kernel (`LaneSums` in
//! src/backend/lanes.rs) and the shader generator (src/backend/gpu/wgsl.rs) all expand it;
//! the GPU buffer layout counts it. Keep the two forms of each line the same arithmetic.

use crate::model::Real;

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

/// Running sums of one measurement window (dimensionless state, f64).
#[derive(Clone, Debug, PartialEq)]
pub struct Sums {
    pub n: usize,
    /// Number of samples.
    pub count: u64,
    /// Sum `k` of [`PER_GYROSCOPE`] for every gyroscope: `per[k][j]`.
    pub per: [Vec<f64>; PER_GYROSCOPE.len()],
    /// Σ (X_j − X_k)² for every pair j < k, in the order of [`pairs`].
    pub diff2: Vec<f64>,
    /// Largest change of any X_j or Y_j over one drive period, between consecutive period
    /// starts (0 for a motion periodic at the drive period).
    pub period_diff: f64,
}

/// The pairs j < k in the order `Sums::diff2` stores them.
pub fn pairs(n: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..n).flat_map(move |j| (j + 1..n).map(move |k| (j, k)))
}

impl Sums {
    pub fn new(n: usize) -> Self {
        Sums {
            n,
            count: 0,
            per: std::array::from_fn(|_| vec![0.0; n]),
            diff2: vec![0.0; n * (n - 1) / 2],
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

    /// Add one sample: drive axes `x`, sense axes `y`, drive phase sin θ and cos θ.
    #[inline]
    pub fn add(&mut self, x: &[f64], y: &[f64], sin: f64, cos: f64) {
        let n = self.n;
        self.count += 1;
        for j in 0..n {
            for (sum, t) in self.per.iter_mut().zip(terms(x[j], y[j], sin, cos)) {
                sum[j] += t;
            }
        }
        let mut p = 0;
        for j in 0..n {
            for k in j + 1..n {
                let d = x[j] - x[k];
                self.diff2[p] += d * d;
                p += 1;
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
            period_diff: self.period_diff.max(other.period_diff),
        }
    }
}
