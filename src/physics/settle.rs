//! When a ring has settled (`[integration] transient = "auto"`): the stroboscopic map's
//! residual, judged in blocks of periods.
//!
//! After every drive period the integrator reports the residual r: the largest change of any
//! x_j or y_j over that period (dimensionless, in units of L = |A_d| / (c w0)), zero on an orbit
//! locked to the drive. Near a stable periodic orbit the residual decays geometrically, by a
//! factor ρ per period (the leading Floquet multiplier's modulus), and the distance still to go
//! is about r / (1 − ρ): a slow transverse mode (ρ near 1, critical slowing down) has a small
//! residual but a large distance, and is not taken for rest. So at the end of each block of
//! [`block_periods`] periods, with m the largest residual in the block and m' that of the block
//! before, ρ = (m / m')^(1/B), and the block is calm when ρ < 1 and m / (1 − ρ) is under the
//! tolerance, or when m itself is a millionth of it (rest to rounding). A ring has settled
//! after two calm blocks in a row, and not before `min_transient_periods`; it stops at
//! `max_transient_periods` either way, unsettled.
//!
//! What it can miss: a residual that shrinks for two blocks and then grows (a ring passing
//! close to a saddle, such as the (0, +s, −s) pattern on its way to (a, a, b)) is judged on those
//! blocks alone; a quasi-periodic or chaotic ring never settles and ends at the cap.
//!
//! The CPU lanes, the scalar reference and the GPU host (from the shader's per-block maximum)
//! all feed this one tracker, so they decide alike.

use crate::physics::plan::{block_periods, Plan, Transient};

/// The settle check of one ring along its transient.
#[derive(Clone, Debug)]
pub struct Settling {
    auto: bool,
    tolerance: f64,
    min: u64,
    max: u64,
    block: u64,
    /// Periods so far, and the largest residual of the current block.
    periods: u64,
    block_max: f64,
    /// The largest residual of the previous block.
    last: Option<f64>,
    /// Calm blocks in a row.
    calm: u32,
    /// The residual that rounding alone leaves (0 in f64; see [`Settling::set_floor`]).
    floor: f64,
}

/// The fraction of the tolerance under which a residual is rest whatever its trend: only a
/// mode slower than 1 − ρ = 1e-6 per period could still be farther than the tolerance.
const REST: f64 = 1e-6;

impl Settling {
    pub fn new(plan: &Plan) -> Settling {
        Settling {
            auto: plan.transient == Transient::Auto,
            tolerance: plan.settle_tolerance,
            min: plan.min_transient_periods,
            max: match plan.transient {
                Transient::Fixed | Transient::Shoot => plan.transient_periods,
                Transient::Auto => plan.max_transient_periods,
            },
            block: block_periods(plan),
            periods: 0,
            block_max: 0.0,
            last: None,
            calm: 0,
            floor: 0.0,
        }
    }

    /// A residual at or under `floor` is rest: what rounding leaves of a ring at rest in the
    /// arithmetic that integrates it (the GPU's f32: [`f32_floor`]), where the decay the
    /// distance estimate needs cannot be seen any more.
    pub fn set_floor(&mut self, floor: f64) {
        self.floor = floor;
    }

    /// Whether the transient is over before its first period (a fixed transient of 0).
    pub fn done_at_start(&self) -> bool {
        self.max == 0
    }

    /// One more period, whose residual is `r`; whether the transient ends with it: settled
    /// (auto), or at its last period (fixed, or the cap of auto).
    pub fn period(&mut self, r: f64) -> bool {
        self.periods += 1;
        // NaN stays (a diverging ring is never calm).
        if r.is_nan() || r > self.block_max {
            self.block_max = r;
        }
        let end = self.periods == self.max;
        let block_end = self.periods.is_multiple_of(self.block);
        if block_end || end {
            let len = match self.periods % self.block {
                0 => self.block,
                k => k,
            };
            self.end_block(len);
        }
        // Judged at block ends only, where the GPU can stop a ring.
        end || (self.auto && block_end && self.settled() && self.periods >= self.min)
    }

    /// Several periods at once, `max_residual` the largest residual among them (the GPU
    /// reports one per dispatch, which is one block); whether the transient ends with them.
    pub fn block(&mut self, periods: u64, max_residual: f64) -> bool {
        // The block's periods but its last, then the last with the maximum.
        self.periods += periods - 1;
        self.period(max_residual)
    }

    fn end_block(&mut self, len: u64) {
        let m = self.block_max;
        let calm = m <= (self.tolerance * REST).max(self.floor)
            || match self.last {
                Some(prev) if m < prev => {
                    let rho = (m / prev).powf(1.0 / len as f64);
                    m / (1.0 - rho) < self.tolerance
                }
                _ => false,
            };
        self.calm = if calm { self.calm + 1 } else { 0 };
        self.last = Some(m);
        self.block_max = 0.0;
    }

    /// Two calm blocks in a row.
    pub fn settled(&self) -> bool {
        self.calm >= 2
    }

    /// Periods integrated so far.
    pub fn periods(&self) -> u64 {
        self.periods
    }
}

/// The residual rounding leaves of one period in f32 for a ring whose largest displacement is
/// `scale` (units of L): one rounding of the state per RK4 step, `steps_per_period` of them,
/// adding up as a random walk.
pub fn f32_floor(scale: f64, steps_per_period: u32) -> f64 {
    scale.max(1.0) * f32::EPSILON as f64 * (steps_per_period as f64).powf(0.75)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn auto(tolerance: f64, min: u64, max: u64) -> Plan {
        Plan {
            transient: Transient::Auto,
            settle_tolerance: tolerance,
            min_transient_periods: min,
            max_transient_periods: max,
            ..Plan::default()
        }
    }

    /// Run residuals r_k = a ρ^k until the tracker stops; (periods, settled).
    fn run(plan: &Plan, a: f64, rho: f64) -> (u64, bool) {
        let mut s = Settling::new(plan);
        let mut k = 0;
        while !s.period(a * rho.powi(k)) {
            k += 1;
        }
        (s.periods(), s.settled())
    }

    /// A fast decay settles once the distance a ρ^k / (1 − ρ) is under the tolerance, at the
    /// block after; a slow one with the same residual does not stop early.
    #[test]
    fn the_distance_not_the_residual_decides() {
        let plan = auto(1e-6, 0, 20_000);
        let b = block_periods(&plan);
        assert_eq!(b, 32);
        // ρ = 0.9: the distance 10 a ρ^k is under 1e-6 from k = 154 on.
        let (periods, settled) = run(&plan, 1.0, 0.9);
        assert!(settled);
        assert!(periods >= 154 && periods <= 154 + 3 * b, "{periods}");
        assert_eq!(periods % b, 0);
        // ρ = 0.9998 (the buckled orientation drift): a residual of 1e-9 is 5e-6 from rest.
        let (periods, settled) = run(&plan, 1e-9, 0.9998);
        let needed = ((1e-6 * 2e-4 / 1e-9_f64).ln() / 0.9998_f64.ln()) as u64;
        assert!(settled && periods >= needed, "{periods} < {needed}");
    }

    /// Quasi-periodic motion (a residual that does not decay) ends at the cap, unsettled; a
    /// ring at rest to rounding settles at the minimum.
    #[test]
    fn no_decay_ends_at_the_cap_and_rest_at_the_minimum() {
        let plan = auto(1e-6, 100, 3000);
        let mut s = Settling::new(&plan);
        let mut k = 0u64;
        while !s.period(0.3 + 0.1 * (k as f64 * 0.7).sin()) {
            k += 1;
        }
        assert_eq!((s.periods(), s.settled()), (3000, false));
        assert_eq!(run(&plan, 1e-15, 1.0), (128, true));
        // NaN is never calm.
        let mut s = Settling::new(&plan);
        while !s.period(f64::NAN) {}
        assert_eq!((s.periods(), s.settled()), (3000, false));
    }

    /// A fixed transient runs its periods, and says at the end whether the ring had settled.
    #[test]
    fn a_fixed_transient_is_judged_at_its_end() {
        let plan = Plan { transient_periods: 1000, ..Plan::default() };
        let (periods, settled) = run(&plan, 1.0, 0.9);
        assert_eq!((periods, settled), (1000, true));
        let (periods, settled) = run(&plan, 1.0, 0.999);
        assert_eq!((periods, settled), (1000, false));
        // One report per block, as the GPU gives them, decides alike.
        let mut s = Settling::new(&plan);
        let mut k = 0;
        loop {
            let len = 32.min(1000 - s.periods());
            let max = (0..len).map(|i| 0.9f64.powi(k + i as i32)).fold(0.0, f64::max);
            k += len as i32;
            if s.block(len, max) {
                break;
            }
        }
        assert_eq!((s.periods(), s.settled()), (1000, true));
    }
}
