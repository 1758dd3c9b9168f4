//! The scalar integration loop of one ring: RK4 through the transient and the measurement
//! windows, feeding the observable sums (the reference the lane kernel and the shaders mirror).

use crate::physics::model::{DriveTable, Noise, Physical, Real, RingParams, Rk4};
use crate::physics::observables::{self, Observables, Sums};
use crate::physics::plan::{lock_in_table, out_of_bounds, step, window_start, Plan};
use crate::physics::settle::Settling;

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
pub fn integrate<T: Real>(phys: &Physical, plan: &Plan, state: &[f64]) -> Observables {
    integrate_observed::<T>(phys, plan, state, |_, _, _, _| {})
}

/// [`integrate`], with `observe(measurement period, step of the period, x, y)` shown every
/// sample the observables take (the dimensionless drive and sense displacements at the start
/// of each measured step): what `gyroscan trace` records.
pub fn integrate_observed<T: Real>(
    phys: &Physical,
    plan: &Plan,
    state: &[f64],
    mut observe: impl FnMut(u64, u64, &[f64], &[f64]),
) -> Observables {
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

    // The transient: fixed, or until the ring settles (crate::physics::settle), judged on the residual
    // of every period.
    let mut settling = Settling::new(plan);
    let mut start = s.clone();
    let mut transient = 0;
    let mut done = settling.done_at_start();
    while !done {
        for _ in 0..p {
            noise.advance(step);
            rk4.step(&ring, &mut s, h, drive.at_step(step), noise.forcing());
            step += 1;
        }
        transient += 1;
        if out_of_bounds(&s) {
            return observables::diverged(n, transient);
        }
        done = settling.period(residual(&s, &start, n));
        start.copy_from_slice(&s);
    }

    let mut windows = vec![Sums::new(n, plan.steps_per_period); plan.windows as usize];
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
            sums.add(&x, &y, sin, cos, k as usize);
            observe(period, k, &x, &y);
            noise.advance(step);
            rk4.step(&ring, &mut s, h, drive.at_step(step), noise.forcing());
            step += 1;
        }
        if out_of_bounds(&s) {
            return observables::diverged(n, transient + period + 1);
        }
    }
    windows[w].add_period(&s, &period_start);
    let end = s.iter().map(|v| v.to_f64()).collect();
    Observables {
        transient_periods: transient,
        settled: settling.settled(),
        ..observables::finish(&windows, &phys.scales(), end)
    }
}

/// The residual of one period from `start` to `now` (dimensionless states of a ring of `n`):
/// the largest change of any x_j or y_j, in f64. Keep in sync with the lane kernel and the
/// shader's `transient`.
pub fn residual<T: Real>(now: &[T], start: &[T], n: usize) -> f64 {
    let mut r: f64 = 0.0;
    for a in [0, 2] {
        for j in a * n..(a + 1) * n {
            r = r.max((now[j].to_f64() - start[j].to_f64()).abs());
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::model::Coupling;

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
        let plan = Plan { steps_per_period: 64, ..Plan::default() };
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
