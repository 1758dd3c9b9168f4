//! Floquet multipliers of the orbit a point settled on: the variational equations integrated over
//! one drive period alongside the orbit (RK4 on the combined system, so the monodromy matrix is
//! the exact linearization of the discrete map the integrator iterates), then the eigenvalues of
//! that 4N × 4N matrix (nalgebra's, bounded: src/physics/eigen.rs).
//!
//! |μ| < 1 for every multiplier: the orbit is stable. Where the leading multiplier leaves the
//! unit circle tells the bifurcation: real through +1 a pitchfork or fold, real through −1 a
//! period doubling, a complex pair a torus.

use std::ops::Range;

use nalgebra::DMatrix;

mod tangent;

use crate::physics::eigen::eigenvalues;
use crate::physics::model::{DriveTable, Physical, RingParams, Rk4};
use crate::physics::plan::{step, Plan};

/// What the leading multiplier is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Real and positive: at |μ| = 1 a pitchfork or fold.
    RealPositive,
    /// Real and negative: at |μ| = 1 a period doubling.
    RealNegative,
    /// A complex pair: at |μ| = 1 a torus (Neimark–Sacker).
    Complex,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::RealPositive => "real_positive",
            Kind::RealNegative => "real_negative",
            Kind::Complex => "complex",
        }
    }
}

/// The leading Floquet multiplier of an orbit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Floquet {
    /// max |μ| over all multipliers.
    pub max_abs: f64,
    pub kind: Kind,
    /// The leading multiplier (re, im).
    pub leading: (f64, f64),
}

impl Floquet {
    /// No multiplier could be computed (see [`eigenvalues`]): a scan row shows none.
    pub const UNKNOWN: Floquet =
        Floquet { max_abs: f64::NAN, kind: Kind::RealPositive, leading: (f64::NAN, f64::NAN) };

    /// Whether the multipliers are known (not [`Floquet::UNKNOWN`]).
    pub fn is_known(&self) -> bool {
        !self.max_abs.is_nan()
    }
}

/// Imaginary part (relative to |μ|) under which a multiplier counts as real.
pub const REAL_TOL: f64 = 1e-6;
/// The same for a monodromy matrix integrated in f32 (GPU): round-off of order 1e-7 splits a
/// degenerate real pair (the two transverse modes of a D3 ring) into a complex pair with
/// imaginary parts of order sqrt(1e-7) ≈ 3e-4.
pub const REAL_TOL_F32: f64 = 1e-3;

/// Monodromy matrix over one drive period of the ring `phys`, starting from the dimensionless
/// state `state` at a period start (drive phase 0).
pub fn monodromy(phys: &Physical, plan: &Plan, state: &[f64]) -> DMatrix<f64> {
    period_map(phys, plan, state).1
}

/// The stroboscopic map P over one drive period from `state` (a period start) and its
/// Jacobian, the monodromy matrix: the state one period later, and M.
pub fn period_map(phys: &Physical, plan: &Plan, state: &[f64]) -> (Vec<f64>, DMatrix<f64>) {
    flow_map(phys, plan, state, 0..plan.steps_per_period as u64)
}

/// The RK4 flow over the steps `steps` (counted from a period start, so the drive phase of
/// step k is k modulo the steps per period) from `state`, without its Jacobian.
pub fn flow(phys: &Physical, plan: &Plan, state: &[f64], steps: Range<u64>) -> Vec<f64> {
    let ring: RingParams<f64> = phys.ring();
    let h = step(&ring, plan);
    let drive = DriveTable::<f64>::new(plan.steps_per_period as usize);
    let mut rk4 = Rk4::new(4 * phys.n);
    let mut s = state.to_vec();
    for k in steps {
        rk4.step(&ring, &mut s, h, drive.at_step(k), [&[], &[], &[]]);
    }
    s
}

/// The RK4 flow over the steps `steps` from `state` and its Jacobian (the variational
/// equations stepped alongside, `tangent`): [`period_map`] over one period, a half-period
/// map over half.
pub fn flow_map(
    phys: &Physical,
    plan: &Plan,
    state: &[f64],
    steps: Range<u64>,
) -> (Vec<f64>, DMatrix<f64>) {
    let ring: RingParams<f64> = phys.ring();
    let h = step(&ring, plan);
    tangent::flow_map(&ring, h, plan.steps_per_period as usize, state, steps)
}

/// The leading multiplier of an f64 monodromy matrix.
pub fn leading(m: DMatrix<f64>) -> Floquet {
    leading_within(m, REAL_TOL)
}

/// The leading multiplier, counting it real when |Im μ| < `real_tol` |μ|.
pub fn leading_within(m: DMatrix<f64>, real_tol: f64) -> Floquet {
    // A monodromy that overflowed (f32 on the GPU) grew past 1e38 in one period: report it as
    // unbounded.
    if !m.iter().all(|v| v.is_finite()) {
        return Floquet {
            max_abs: f64::INFINITY,
            kind: Kind::RealPositive,
            leading: (f64::INFINITY, 0.0),
        };
    }
    match eigenvalues(&m) {
        Some(z) => leading_of(z.iter(), real_tol),
        None => Floquet::UNKNOWN,
    }
}

/// The leading multiplier among `multipliers`, counting it real when |Im μ| < `real_tol` |μ|.
pub fn leading_of<'a>(
    multipliers: impl Iterator<Item = &'a nalgebra::Complex<f64>>,
    real_tol: f64,
) -> Floquet {
    let mut best = (0.0, (0.0, 0.0));
    for z in multipliers {
        let a = z.norm();
        // A NaN multiplier (not computed) makes the stability unknown.
        if a > best.0 || a.is_nan() {
            best = (a, (z.re, z.im));
        }
    }
    let (max_abs, (re, im)) = best;
    if max_abs.is_nan() {
        return Floquet::UNKNOWN;
    }
    let kind = if im.abs() > real_tol * max_abs {
        Kind::Complex
    } else if re >= 0.0 {
        Kind::RealPositive
    } else {
        Kind::RealNegative
    };
    Floquet { max_abs, kind, leading: (re, im) }
}

/// Floquet analysis of the orbit through `state` (dimensionless, at a period start).
pub fn floquet(phys: &Physical, plan: &Plan, state: &[f64]) -> Floquet {
    leading(monodromy(phys, plan, state))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An overflowed monodromy is unbounded, at once (not an endless eigenvalue iteration).
    #[test]
    fn non_finite_monodromy_is_unbounded() {
        let mut m = DMatrix::<f64>::identity(4, 4);
        m[(1, 2)] = f64::NAN;
        let f = leading_within(m, REAL_TOL);
        assert_eq!(f.max_abs, f64::INFINITY);
    }

    /// Linear uncoupled gyroscopes without rotation: every multiplier of the damped oscillator
    /// has |μ| = exp(−γ T / 2), γ = c / (m w0), T the period in units of 1/w0.
    #[test]
    fn linear_damped_multipliers_match_the_closed_form() {
        let p = Physical { cubic: 0.0, lambda: 0.0, omega_z: 0.0, ..Physical::default() };
        let plan = Plan::default();
        let f = floquet(&p, &plan, &[0.0; 12]);
        let ring: RingParams<f64> = p.ring();
        let period = 2.0 * std::f64::consts::PI / ring.drive_frequency;
        let expect = (-ring.damping[0] * period / 2.0).exp();
        // RK4 at 64 steps per period reproduces the decay per period to 3e-7.
        assert!((f.max_abs - expect).abs() < 1e-6, "{} vs {expect}", f.max_abs);
        assert_eq!(f.kind, Kind::Complex);
    }

    /// The monodromy matrix maps a small perturbation of the orbit over one period.
    #[test]
    fn monodromy_predicts_a_perturbed_orbit() {
        let p = Physical::default();
        let plan = Plan::default();
        let mut s0 = crate::physics::plan::initial_state(&p, &plan, None);
        s0[1] = 0.3;
        s0[3] = -0.2;
        let m = monodromy(&p, &plan, &s0);
        let ring: RingParams<f64> = p.ring();
        let h = step(&ring, &plan);
        let drive = DriveTable::<f64>::new(64);
        let run = |s: &mut Vec<f64>| {
            let mut rk = Rk4::new(12);
            for k in 0..64 {
                rk.step(&ring, s, h, drive.at_step(k), [&[]; 3]);
            }
        };
        let eps = 1e-7;
        let (mut a, mut b) = (s0.clone(), s0.clone());
        b[4] += eps;
        run(&mut a);
        run(&mut b);
        for i in 0..12 {
            let predicted = m[(i, 4)] * eps;
            assert!((b[i] - a[i] - predicted).abs() < 1e-5 * eps.max(predicted.abs()) + 1e-13);
        }
    }
}
