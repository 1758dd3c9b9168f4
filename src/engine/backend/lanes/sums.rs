//! The running sums of [`LANES`] rings side by side (`Sums` of src/physics/observables/sums.rs for
//! every lane), in the loop shapes of the lane kernel ([`Shape`]).

use crate::physics::observables::{terms, Sums, PER_GYROSCOPE};

use super::{Lane, Shape, State, LANES, ZERO};

/// `LaneSums::$name`, one sample of every lane added, its loops over gyroscopes made by `$each`
/// (the two kernels' shapes, see [`super::rk4_step`]), the pair sums' by `each_pair!` in both. Keep
/// in sync with `Sums::add`.
macro_rules! lane_sums_add {
    ($each:ident, $name:ident) => {
        #[inline(always)]
        fn $name(&mut self, s: &State<N>, sin: f64, cos: f64) {
            self.count += 1;
            let (x, y) = (&s[0], &s[2]);
            $each!(N, j, {
                for l in 0..LANES {
                    let t = terms(x[j][l], y[j][l], sin, cos);
                    for k in 0..PER_GYROSCOPE.len() {
                        self.v[k][j][l] += t[k];
                    }
                }
            });
            each_pair!(N, j, k, {
                for l in 0..LANES {
                    let d = x[j][l] - x[k][l];
                    self.diff2[j][k][l] += d * d;
                }
            });
        }
    };
}

/// Running sums of every lane: those of [`PER_GYROSCOPE`] (`v[k][j][l]`), and the pair sums
/// in the upper triangle of `diff2`. Keep in sync with `Sums::add`.
pub(super) struct LaneSums<const N: usize> {
    count: u64,
    v: [[Lane; N]; PER_GYROSCOPE.len()],
    diff2: [[Lane; N]; N],
    period_diff: Lane,
}

impl<const N: usize> LaneSums<N> {
    pub(super) fn new() -> Self {
        LaneSums {
            count: 0,
            v: [[ZERO; N]; PER_GYROSCOPE.len()],
            diff2: [[ZERO; N]; N],
            period_diff: ZERO,
        }
    }

    /// Keep in sync with `Sums::add_period`.
    pub(super) fn add_period(&mut self, now: &State<N>, then: &State<N>) {
        for a in [0, 2] {
            for j in 0..N {
                for l in 0..LANES {
                    let d = (now[a][j][l] - then[a][j][l]).abs();
                    self.period_diff[l] = self.period_diff[l].max(d);
                }
            }
        }
    }

    #[inline(always)]
    pub(super) fn add<const WIDE: bool>(&mut self, s: &State<N>, sin: f64, cos: f64) {
        if Shape::<N, WIDE>::WRITTEN {
            self.add_written(s, sin, cos)
        } else {
            self.add_loops(s, sin, cos)
        }
    }

    lane_sums_add!(loop_gyroscopes, add_loops);
    lane_sums_add!(each_gyroscope, add_written);

    /// The sums of lane `l`.
    pub(super) fn lane(&self, l: usize) -> Sums {
        let field = |f: usize| (0..N).map(|j| self.v[f][j][l]).collect::<Vec<f64>>();
        Sums {
            n: N,
            count: self.count,
            per: std::array::from_fn(field),
            diff2: crate::physics::observables::pairs(N)
                .map(|(j, k)| self.diff2[j][k][l])
                .collect(),
            fold: Vec::new(),
            u2: Vec::new(),
            period_diff: self.period_diff[l],
        }
    }
}
