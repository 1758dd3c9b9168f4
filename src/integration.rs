//! Integrating one ring: the run plan (steps per period, transient, measurement window), the
//! seeded initial state, and the loop that feeds the observable sums.

use crate::model::{DriveTable, Noise, Physical, Real, RingParams, Rk4};
use crate::observables::{self, Observables, Sums};

/// How long and how finely each ring is integrated, and how it starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Integration {
    /// RK4 steps per drive period (the step is 2π / (w_d · steps_per_period)).
    pub steps_per_period: u32,
    /// Drive periods integrated and discarded before measuring.
    pub transient_periods: u64,
    /// Drive periods over which the observables are measured (cut into `windows`).
    pub measure_periods: u64,
    /// Seed of the initial perturbation.
    pub seed: u64,
    /// Size of the seeded random initial displacement, as a fraction of the length scale
    /// L = |A_d| / (c w0) (see README).
    pub perturbation: f64,
    /// Whether to compute the Floquet multipliers of every point's final orbit.
    pub floquet: bool,
    /// Seeded starts per point (start r uses seed + r); the row reports start 0 and the
    /// fraction of starts ending in each class.
    pub initial_conditions: u32,
    /// Continuation along the last axis (see [`crate::sweep`]).
    pub sweep: crate::sweep::Sweep,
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

impl Default for Integration {
    fn default() -> Self {
        Integration {
            steps_per_period: 64,
            transient_periods: 1000,
            measure_periods: 100,
            seed: 1,
            perturbation: 1e-4,
            floquet: true,
            initial_conditions: 1,
            sweep: crate::sweep::Sweep::None,
            windows: 2,
            realizations: 1,
            compare_uncoupled: false,
        }
    }
}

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

/// Dimensionless initial state `[X, X', Y, Y']` of a ring: the explicit state when given,
/// otherwise rest plus a seeded random displacement of every X_j and Y_j (no symmetry left).
pub fn initial_state(
    phys: &Physical,
    plan: &Integration,
    explicit: Option<&InitialState>,
) -> Vec<f64> {
    seeded_state(phys, plan, plan.seed, explicit)
}

/// [`initial_state`] with the perturbation drawn from `seed` instead of the plan's.
pub fn seeded_state(
    phys: &Physical,
    plan: &Integration,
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

fn out_of_bounds<T: Real>(s: &[T]) -> bool {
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
pub fn window_start(plan: &Integration, w: u64) -> u64 {
    w * plan.measure_periods / plan.windows as u64
}

/// Runs of each point: every realization and seeded start, and the uncoupled reference.
pub fn runs_per_point(plan: &Integration) -> u64 {
    let r = plan.realizations.max(1) as u64;
    r * plan.initial_conditions.max(1) as u64 + if plan.compare_uncoupled { r } else { 0 }
}

/// The number of ring-steps (one ring advanced one RK4 step) of `points` points of a plan,
/// over all their runs.
pub fn ring_steps(plan: &Integration, points: usize) -> f64 {
    points as f64
        * runs_per_point(plan) as f64
        * (plan.transient_periods + plan.measure_periods) as f64
        * plan.steps_per_period as f64
}

/// The dimensionless RK4 step: one drive period 2π/ν split into `steps_per_period` steps.
pub fn step<T: Real>(ring: &RingParams<T>, plan: &Integration) -> f64 {
    2.0 * std::f64::consts::PI / (ring.drive_frequency * plan.steps_per_period as f64)
}

/// The OU state of a ring along its run, and the sense-axis forcing q_j z_j at the start, the
/// middle and the end of the current step (all empty without noise).
struct NoisePath<T> {
    noise: Option<Noise<T>>,
    z: Vec<T>,
    mid: Vec<T>,
    forcing: [Vec<T>; 3],
}

impl<T: Real> NoisePath<T> {
    fn new(noise: Option<Noise<T>>, n: usize) -> Self {
        let z = noise.as_ref().map_or(Vec::new(), |x| x.start(n));
        let len = z.len();
        NoisePath {
            noise,
            mid: vec![T::ZERO; len],
            z,
            forcing: std::array::from_fn(|_| vec![T::ZERO; len]),
        }
    }

    /// Draw the noise of step `step`: z_j at its middle and end.
    #[inline]
    fn advance(&mut self, step: u64) {
        let Some(noise) = &self.noise else { return };
        for (f, (&g, &z)) in self.forcing[0].iter_mut().zip(noise.gain.iter().zip(&self.z)) {
            *f = g * z;
        }
        noise.advance(step as u32, &mut self.z, &mut self.mid);
        for j in 0..self.z.len() {
            self.forcing[1][j] = noise.gain[j] * self.mid[j];
            self.forcing[2][j] = noise.gain[j] * self.z[j];
        }
    }

    fn forcing(&self) -> [&[T]; 3] {
        [&self.forcing[0], &self.forcing[1], &self.forcing[2]]
    }
}

/// Integrate one ring in scalar type `T` from `state` (dimensionless) through the transient and
/// the measurement window; observables accumulate in f64 as the GPU host does.
pub fn integrate<T: Real>(phys: &Physical, plan: &Integration, state: &[f64]) -> Observables {
    let ring: RingParams<T> = phys.ring();
    let n = phys.n;
    let p = plan.steps_per_period as u64;
    let h64 = step(&ring, plan);
    let h = T::from_f64(h64);
    let drive = DriveTable::<T>::new(p as usize);
    let lock_in = lock_in_table(plan.steps_per_period);

    let mut s: Vec<T> = state.iter().map(|&v| T::from_f64(v)).collect();
    let mut rk4 = Rk4::new(4 * n);
    let mut step: u64 = 0;
    let mut noise = NoisePath::new(phys.noise(&ring, h64), n);

    for t in 0..plan.transient_periods {
        for _ in 0..p {
            noise.advance(step);
            rk4.step(&ring, &mut s, h, drive.at_step(step), noise.forcing());
            step += 1;
        }
        if out_of_bounds(&s) {
            return observables::diverged(n, t + 1);
        }
    }

    let mut windows = vec![Sums::new(n); plan.windows as usize];
    let (mut x, mut y) = (vec![0.0; n], vec![0.0; n]);
    let mut period_start = s.clone();
    let mut w = 0;
    for period in 0..plan.measure_periods {
        if period == window_start(plan, w as u64 + 1) {
            w += 1;
        }
        let sums = &mut windows[w];
        if period > 0 {
            sums.add_period(&s, &period_start);
            period_start.copy_from_slice(&s);
        }
        for k in 0..p {
            for j in 0..n {
                x[j] = s[j].to_f64();
                y[j] = s[2 * n + j].to_f64();
            }
            let (sin, cos) = lock_in[k as usize];
            sums.add(&x, &y, sin, cos);
            noise.advance(step);
            rk4.step(&ring, &mut s, h, drive.at_step(step), noise.forcing());
            step += 1;
        }
        if out_of_bounds(&s) {
            return observables::diverged(n, plan.transient_periods + period + 1);
        }
    }
    windows[w].add_period(&s, &period_start);
    let end = s.iter().map(|v| v.to_f64()).collect();
    observables::finish(&windows, &phys.scales(), end)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Coupling;

    /// A linear sense axis driven by the OU noise alone, Y'' = −γY' − kY + q z: the variance of
    /// Y over a long run equals the stationary covariance of the linear system (Y, Y', z), which
    /// solves A P + P Aᵀ + B Bᵀ = 0. Checks the noise's scale (D, τ_c), its entry into the
    /// model and the RK4 scheme with the OU path sampled at half steps.
    #[test]
    fn noise_driven_linear_oscillator_has_the_lyapunov_variance() {
        let phys = Physical {
            n: 2,
            lambda: 0.0,
            omega_z: 0.0,
            cubic: 0.0,
            damping: 0.2 * 1e-9 * (2.6494f64 / 1e-9).sqrt(),
            drive_frequency: (2.6494f64 / 1e-9).sqrt(),
            noise_d: 1e-16,
            tau_c: 2.0 / (2.6494f64 / 1e-9).sqrt(),
            coupling: Coupling::Bidirectional,
            ..Physical::default()
        };
        let plan = Integration { steps_per_period: 64, ..Integration::default() };
        let ring: RingParams<f64> = phys.ring();
        let (gamma, k, q, theta) =
            (ring.damping[0], ring.stiffness[0], ring.noise_gain[0], ring.noise_time);
        assert!(
            (gamma - 0.2).abs() < 1e-12 && (k - 1.0).abs() < 1e-12 && (theta - 2.0).abs() < 1e-9
        );

        // vec(A P + P Aᵀ) = (I ⊗ A + A ⊗ I) vec(P) = −vec(B Bᵀ).
        let a = nalgebra::Matrix3::new(0.0, 1.0, 0.0, -k, -gamma, q, 0.0, 0.0, -1.0 / theta);
        let i3 = nalgebra::Matrix3::<f64>::identity();
        let op = i3.kronecker(&a) + a.kronecker(&i3);
        let mut bb = nalgebra::DVector::zeros(9);
        bb[8] = -2.0 / theta;
        let p = op.lu().solve(&bb).unwrap();
        let var_y = p[0];

        let h = step(&ring, &plan);
        let mut noise = NoisePath::new(phys.noise(&ring, h), 2);
        let mut s = vec![0.0; 8];
        let mut rk4 = Rk4::new(8);
        let zero = DriveTable::<f64>::new(64);
        let (burn, steps) = (20_000u64, 2_000_000u64);
        let mut sum2 = [0.0; 2];
        for k in 0..burn + steps {
            noise.advance(k);
            // The drive acts on X only (Ω_z = 0 decouples Y); keep it for the mirror's sake.
            rk4.step(&ring, &mut s, h, zero.at_step(k), noise.forcing());
            if k >= burn {
                sum2[0] += s[4] * s[4];
                sum2[1] += s[5] * s[5];
            }
        }
        for (j, s2) in sum2.iter().enumerate() {
            let v = s2 / steps as f64;
            // 2·10⁶ steps of 0.1 are ~10⁴ correlation times of Y (2/γ = 10): about 1.5 %.
            assert!((v / var_y - 1.0).abs() < 0.06, "gyroscope {j}: var {v}, Lyapunov {var_y}");
        }
    }
}
