//! The run plan of every ring of a grid (`[integration]`): steps per period, transient,
//! measurement windows, runs per point and their seeds, sweeps, and the seeded initial state.

use crate::physics::model::random::uniform;
use crate::physics::model::{Physical, Real, RingParams};

/// How long and how finely each ring is integrated, and how it starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// RK4 steps per drive period (the step is 2π / (w_d · steps_per_period)).
    pub steps_per_period: u32,
    /// Drive periods integrated and discarded before measuring (`transient = "fixed"`).
    pub transient_periods: u64,
    /// Whether each ring runs the fixed `transient_periods` or as long as it needs to settle
    /// (see [`crate::physics::settle`]).
    pub transient: Transient,
    /// `transient = "auto"`: the distance to rest (units of L) a ring must be estimated under.
    pub settle_tolerance: f64,
    /// `transient = "auto"`: the shortest and the longest transient, in drive periods.
    pub min_transient_periods: u64,
    pub max_transient_periods: u64,
    /// Drive periods over which the observables are measured (cut into `windows`).
    pub measure_periods: u64,
    /// Seed of the initial perturbation.
    pub seed: u64,
    /// Size of the seeded random initial displacement, as a fraction of the length scale
    /// L = |A_d| / (c w0) (see docs/model.md).
    pub perturbation: f64,
    /// Whether to compute the Floquet multipliers of every point's final orbit.
    pub floquet: bool,
    /// Seeded starts per point (start r uses seed + r); the row reports start 0 and the
    /// fraction of starts ending in each class.
    pub initial_conditions: u32,
    /// Continuation along the last axis (see [`crate::engine::evaluate::sweep`]).
    pub sweep: Sweep,
    /// Equal windows the measurement is cut into (by whole periods, see [`window_start`]): the
    /// summed sense output's phase in each feeds `phase_drift`; `settle` compares the first
    /// and the second half of them.
    pub windows: u32,
    /// Realizations per point: realization r is the run with seed + r (its own initial
    /// perturbation, mass draws and noise); the row reports their mean and standard deviation.
    pub realizations: u32,
    /// Also integrate every realization uncoupled (λ = 0, same masses, noise and start) for
    /// `phase_drift_uncoupled` and `phase_drift_ratio`.
    pub compare_uncoupled: bool,
}

impl Plan {
    /// Seed of realization `r`: its mass draws and noise (seed + r).
    pub fn realization_seed(&self, r: u32) -> u64 {
        self.seed.wrapping_add(r as u64)
    }

    /// Seed of the initial perturbation of start `s` of realization `r` (seed + r + s).
    pub fn start_seed(&self, r: u32, s: u32) -> u64 {
        self.realization_seed(r).wrapping_add(s as u64)
    }
}

impl Default for Plan {
    fn default() -> Self {
        Plan {
            steps_per_period: 64,
            transient_periods: 1000,
            transient: Transient::Fixed,
            settle_tolerance: DEFAULT_SETTLE_TOLERANCE,
            min_transient_periods: 100,
            max_transient_periods: 20_000,
            measure_periods: 100,
            seed: 1,
            perturbation: 1e-4,
            floquet: true,
            initial_conditions: 1,
            sweep: Sweep::None,
            windows: 2,
            realizations: 1,
            compare_uncoupled: false,
        }
    }
}

/// `[integration] transient`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transient {
    /// `transient_periods` periods for every ring.
    Fixed,
    /// Each ring until it settles, from `min_transient_periods` to `max_transient_periods`.
    Auto,
    /// `transient_periods` (default [`SHOOT_TRANSIENT_PERIODS`]), then Newton on the period map
    /// for the periodic orbit ([`crate::engine::orbit`]); a ring Newton cannot settle integrates as
    /// `Auto` does. The backends never see it: [`crate::engine::orbit::shoot`] hands them fixed and
    /// adaptive plans, and a backend given it runs the fixed `transient_periods`.
    Shoot,
}

/// `transient = "shoot"`: the default transient before Newton, in drive periods (the issue's
/// prototype: after 50 periods Newton converged at all 128 points of the example map, after 20
/// it lost 7; measured again in docs/transients.md).
pub const SHOOT_TRANSIENT_PERIODS: u64 = 50;

/// Default of `[integration] settle_tolerance` (units of L; see docs/transients.md).
pub const DEFAULT_SETTLE_TOLERANCE: f64 = 1e-4;

/// RK4 steps per dispatch of the GPU, well under lavapipe's 65,535 loop iterations per
/// invocation; a transient is judged ([`crate::physics::settle`]) at the end of each block of
/// [`block_periods`] periods, which is one such dispatch.
pub const CHUNK_STEPS: u64 = 2048;

/// Drive periods per block of the settle check: as many as fit in [`CHUNK_STEPS`] steps.
pub fn block_periods(plan: &Plan) -> u64 {
    (CHUNK_STEPS / plan.steps_per_period as u64).max(1)
}

/// The longest transient a ring of this plan may run, in periods.
pub fn longest_transient(plan: &Plan) -> u64 {
    match plan.transient {
        Transient::Fixed => plan.transient_periods,
        Transient::Auto => plan.max_transient_periods,
        // An estimate: the transient and about six Newton iterations of a small ring.
        Transient::Shoot => plan.transient_periods + SHOOT_ESTIMATE_PERIODS,
    }
}

/// What the cost estimates count for a shoot's Newton iterations, in periods of one ring (six
/// iterations of an N = 3 ring's 13 tangent columns are 78).
pub const SHOOT_ESTIMATE_PERIODS: u64 = 80;

/// Explicit initial state in SI units: displacement (m) and velocity (m/s) of each axis.
#[derive(Clone, Debug, PartialEq)]
pub struct InitialState {
    pub x: Vec<f64>,
    pub vx: Vec<f64>,
    pub y: Vec<f64>,
    pub vy: Vec<f64>,
}

/// |X| or |Y| (dimensionless, in units of L) beyond which a ring counts as diverged.
pub const DIVERGENCE_BOUND: f64 = 1e6;

/// Dimensionless initial state `[X, X', Y, Y']` of a ring: the explicit state when given,
/// otherwise rest plus a seeded random displacement of every X_j and Y_j (no symmetry left).
pub fn initial_state(phys: &Physical, plan: &Plan, explicit: Option<&InitialState>) -> Vec<f64> {
    seeded_state(phys, plan, plan.seed, explicit)
}

/// [`initial_state`] with the perturbation drawn from `seed` instead of the plan's.
pub fn seeded_state(
    phys: &Physical,
    plan: &Plan,
    seed: u64,
    explicit: Option<&InitialState>,
) -> Vec<f64> {
    let n = phys.n;
    let sc = phys.scales();
    let mut s = vec![0.0; 4 * n];
    match explicit {
        Some(init) => {
            for j in 0..n {
                s[j] = init.x[j] / sc.length;
                s[n + j] = init.vx[j] / (sc.length * sc.w0);
                s[2 * n + j] = init.y[j] / sc.length;
                s[3 * n + j] = init.vy[j] / (sc.length * sc.w0);
            }
        }
        None => {
            for j in 0..n {
                s[j] = plan.perturbation * uniform(seed, 2 * j as u64);
                s[2 * n + j] = plan.perturbation * uniform(seed, 2 * j as u64 + 1);
            }
        }
    }
    s
}

pub fn out_of_bounds<T: Real>(s: &[T]) -> bool {
    let bound = T::from_f64(DIVERGENCE_BOUND);
    s.iter().any(|v| !v.is_finite() || v.abs() > bound)
}

/// (sin θ_k, cos θ_k) of the drive phase θ_k = 2π k / P at the start of step k of a period,
/// for the lock-in sums.
pub fn lock_in_table(steps_per_period: u32) -> Vec<(f64, f64)> {
    let p = steps_per_period as f64;
    (0..steps_per_period)
        .map(|k| {
            let th = 2.0 * std::f64::consts::PI * k as f64 / p;
            (th.sin(), th.cos())
        })
        .collect()
}

/// First measurement period of window `w` (w = windows gives the end of the window).
pub fn window_start(plan: &Plan, w: u64) -> u64 {
    w * plan.measure_periods / plan.windows as u64
}

/// Runs of each point: every realization and seeded start, and the uncoupled reference.
pub fn runs_per_point(plan: &Plan) -> u64 {
    let r = plan.realizations.max(1) as u64;
    r * plan.initial_conditions.max(1) as u64 + if plan.compare_uncoupled { r } else { 0 }
}

/// The number of ring-steps (one ring advanced one RK4 step) of `points` points of a plan,
/// over all their runs; with `transient = "auto"`, the most they may take.
pub fn ring_steps(plan: &Plan, points: usize) -> f64 {
    points as f64
        * runs_per_point(plan) as f64
        * (longest_transient(plan) + plan.measure_periods) as f64
        * plan.steps_per_period as f64
}

/// The ring-steps of one point whose runs took `transient` transient periods (all of a fixed
/// transient; with `transient = "auto"` the point's longest, so several runs per point are
/// counted at their longest).
pub fn point_ring_steps(plan: &Plan, transient: u64) -> f64 {
    let transient = match plan.transient {
        Transient::Fixed | Transient::Shoot => plan.transient_periods,
        Transient::Auto => transient,
    };
    runs_per_point(plan) as f64
        * (transient + plan.measure_periods) as f64
        * plan.steps_per_period as f64
}

/// The dimensionless RK4 step: one drive period 2π/ν split into `steps_per_period` steps.
pub fn step<T: Real>(ring: &RingParams<T>, plan: &Plan) -> f64 {
    2.0 * std::f64::consts::PI / (ring.drive_frequency * plan.steps_per_period as f64)
}

/// `[integration] sweep`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sweep {
    /// Every point from the seeded start.
    None,
    /// Along the last axis from its first value to its last.
    Up,
    /// Along the last axis from its last value to its first.
    Down,
}

impl Sweep {
    pub fn name(self) -> &'static str {
        match self {
            Sweep::None => "none",
            Sweep::Up => "up",
            Sweep::Down => "down",
        }
    }
}
