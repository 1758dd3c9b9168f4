//! Periodic orbits of the drive period: the fixed points u = P(u) of the stroboscopic map P
//! (one drive period of the scan's own RK4, [`crate::physics::floquet::period_map`]), found by Newton on
//! P(u) − u = 0 with the monodromy M = ∂P/∂u as its Jacobian, and how to leave one that is
//! unstable along its unstable direction ([`unstable_direction`]). [`shoot`] runs it for
//! whole batches of rings on a backend: what `transient = "shoot"` does. The synchronized
//! orbit that `boundary` and `continue` start from lives here too ([`synchronized_orbit`]), and
//! the orbit condition `continue` corrects ([`Condition`], full or half-period symmetric).
//!
//! Newton's step solves (M − I) δ = −(P(u) − u). It converges in a few iterations whatever the
//! damping and does not slow down near the pitchfork as integration does: the transverse mode
//! that relaxes by a factor ρ ≈ 1 per period is one eigenvalue ρ − 1 of M − I, small but
//! resolved.

mod batch;
mod condition;
pub mod shoot;

pub use batch::{Batcher, Seat};
pub use condition::{alike, at, Condition, Eval, Residual, Solved};

use nalgebra::{DMatrix, DVector, LU};

use crate::physics::model::Physical;
use crate::physics::plan::{InitialState, Plan};

/// Newton has converged when max |P(u) − u| is under this fraction of max |u| (f64 rounding
/// of one period leaves ~1e-15 of it).
pub const RESIDUAL_TOL: f64 = 1e-10;

/// ... and the Newton step to the orbit under this fraction of it: a residual r leaves the ring
/// about r/(1 − μ) off the orbit, far more than r where a mode is nearly neutral (1 − μ = 2e-4
/// in the buckled N = 3 ring at λ = −0.884).
pub const STEP_TOL: f64 = 1e-9;

/// A residual this small (relative to the scale) is f64 round-off of one period's flow: on the
/// orbit whatever the step says.
pub const ROUND_OFF: f64 = 1e-13;

/// Evaluations of the period map (with its monodromy or without) allowed per shot before the
/// ring is integrated instead.
pub const MAX_ITERATIONS: u32 = 40;

/// The largest Newton step, as a fraction of max(|u|, [`STEP_FLOOR`]): a start far from the
/// orbit is walked towards it rather than thrown onto another one.
pub const STEP_CAP: f64 = 0.25;

/// The state scale under which the step cap does not shrink (units of L, in which the forced
/// orbits' amplitudes are of order 0.01 to 1): a start at rest may step.
pub const STEP_FLOOR: f64 = 0.1;

/// The smallest state scale the tolerances and the step cap are relative to (units of L).
pub const SCALE_FLOOR: f64 = 1e-6;

/// max |v_i|.
pub fn norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The scale of state `u` for the tolerances: max |u_i|, at least [`SCALE_FLOOR`].
pub fn scale(u: &[f64]) -> f64 {
    norm(u).max(SCALE_FLOOR)
}

/// Newton on P(u) − u = 0 for one ring, as a chord method: the LU of M − I is kept and reused
/// while the residual shrinks by [`CONTRACTION`] per step, and M is computed again (a
/// tangent integration, 4N columns) only where it does not; each chord step needs only P(u),
/// one period of the orbit. The orbit found comes with a monodromy computed within [`NEAR`]
/// of it, its multipliers those of the orbit.
pub struct Newton {
    /// The current iterate.
    pub u: Vec<f64>,
    chord: Option<Chord>,
    /// The residual of the last step taken.
    last: f64,
    /// The step last taken: a chord step whose end's residual is no smaller is taken back.
    trial: Option<Trial>,
    /// Evaluations of P so far (with M or without).
    pub evaluations: u32,
}

/// The step last taken: from where, the residual there, and whether M was computed there
/// (else it is the chord's M of an earlier iterate).
struct Trial {
    from: Vec<f64>,
    residual: f64,
    exact: bool,
}

/// M − I factored, M, and the state it was computed at.
struct Chord {
    lu: LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    m: DMatrix<f64>,
    at: Vec<f64>,
}

/// A chord step is taken while the residual shrinks at least by this factor per step.
pub const CONTRACTION: f64 = 0.25;

/// The orbit's monodromy may be one computed this close to it (a fraction of max |u|): its
/// multipliers are then those of the orbit to about as much.
pub const NEAR: f64 = 1e-8;

/// What one evaluation of P gave.
#[derive(Debug)]
pub enum Outcome {
    /// On the orbit: u is the fixed point, `m` its monodromy.
    Converged { residual: f64, m: DMatrix<f64> },
    /// Go on: the next evaluation at [`Newton::u`] needs M if [`Newton::needs_jacobian`].
    Continue,
    /// M − I is singular, or P(u) or the step is not finite.
    Failed,
}

impl Newton {
    pub fn new(u: Vec<f64>) -> Newton {
        Newton { u, chord: None, last: f64::INFINITY, trial: None, evaluations: 0 }
    }

    /// Whether the next evaluation must bring the monodromy at [`Newton::u`].
    pub fn needs_jacobian(&self) -> bool {
        self.chord.is_none()
    }

    /// Take P(u) = `pu` at the current iterate, with its monodromy `m` where
    /// [`Newton::needs_jacobian`] said so.
    pub fn take(&mut self, pu: &[f64], m: Option<DMatrix<f64>>) -> Outcome {
        self.evaluations += 1;
        let fresh = m.is_some();
        if let Some(m) = m {
            let dim = self.u.len();
            let lu = (&m - DMatrix::identity(dim, dim)).lu();
            self.chord = Some(Chord { lu, m, at: self.u.clone() });
        }
        let Some(chord) = &self.chord else { return Outcome::Failed };
        let f = DVector::from_iterator(self.u.len(), pu.iter().zip(&self.u).map(|(p, x)| p - x));
        let residual = f.amax();
        if !residual.is_finite() {
            return Outcome::Failed;
        }
        let s = scale(&self.u);
        let Some(mut du) = chord.lu.solve(&(-f)) else { return Outcome::Failed };
        let size = du.amax();
        if !size.is_finite() {
            return Outcome::Failed;
        }
        // On the orbit: a small residual, and a small Newton step (near a nearly neutral mode,
        // 1 − μ small, a small residual is still far off: the step says how far).
        if residual <= RESIDUAL_TOL * s && (size <= STEP_TOL * s || residual <= ROUND_OFF * s) {
            let away = norm(&self.u.iter().zip(&chord.at).map(|(a, b)| a - b).collect::<Vec<_>>());
            if fresh || away <= NEAR * s {
                return Outcome::Converged { residual, m: chord.m.clone() };
            }
            // The orbit, but M from too far off it: once more with M here.
            self.chord = None;
            return Outcome::Continue;
        }
        if let Some(t) = self.trial.take() {
            if residual >= t.residual && !t.exact {
                // A chord step that overshot: back, and M there. (A Newton step that did is
                // taken all the same: near a nearly neutral mode its way to the orbit may pass
                // larger residuals, and halving it stalls.)
                self.u = t.from;
                self.chord = None;
                return Outcome::Continue;
            }
        }
        if !fresh && residual > CONTRACTION * self.last {
            // The chord no longer contracts: M again at this iterate.
            self.chord = None;
            self.last = residual;
            return Outcome::Continue;
        }
        let cap = STEP_CAP * s.max(STEP_FLOOR);
        if size > cap {
            du *= cap / size;
        }
        let (from, exact) = (self.u.clone(), fresh);
        self.u.iter_mut().zip(du.iter()).for_each(|(a, d)| *a += d);
        self.trial = Some(Trial { from, residual, exact });
        self.last = residual;
        Outcome::Continue
    }
}

/// Relative shift of the inverse iteration off the multiplier (the eigenvalues come from an
/// f64 decomposition, accurate to ~1e-13 of them).
const SHIFT: f64 = 1e-7;

/// Under this relative size the drift has no component along the unstable direction: the ring
/// lies on an invariant subspace the direction leaves (an exactly symmetric start), and never
/// leaves the orbit by itself.
pub const ON_SUBSPACE: f64 = 1e-9;

/// The direction along which a state `d` away from an orbit with monodromy `m` and the real
/// multiplier `mu` (|mu| > 1) leaves it: the component of `d` in the eigenspace of `mu`, by
/// three steps of inverse iteration from `d` (a degenerate pair, the two transverse modes of a
/// D_3 ring, included), normalized to max |w| = 1, pointing the way `d` lies. `None`
/// where `d` has no such component, relative to itself, above [`ON_SUBSPACE`] (after three
/// steps the other eigenspaces' share is down by (1e-7 μ / gap)³).
pub fn unstable_direction(m: &DMatrix<f64>, mu: f64, d: &[f64]) -> Option<Vec<f64>> {
    let dim = d.len();
    let size = norm(d);
    if size == 0.0 || !size.is_finite() {
        return None;
    }
    let shift = SHIFT * mu.abs();
    let lu: LU<f64, nalgebra::Dyn, nalgebra::Dyn> =
        (m - DMatrix::identity(dim, dim) * (mu + shift)).lu();
    let mut w = DVector::from_column_slice(d);
    let mut gain = 1.0;
    for _ in 0..3 {
        w = lu.solve(&w)?;
        let a = w.amax();
        if !a.is_finite() || a == 0.0 {
            return None;
        }
        gain *= a * shift;
        w /= a;
    }
    if gain / size < ON_SUBSPACE {
        return None;
    }
    // (M − σ)⁻³ multiplies the component c v by 1 / (μ − σ)³ < 0: the drift's side is −w.
    Some(w.iter().map(|x| -x).collect())
}

/// The synchronized orbit of `model`: its state at a period start after `plan`'s transient,
/// integrated from rest, an exactly symmetric start (which stays exactly symmetric in floating
/// point, also where the orbit is unstable). `boundary` bisects its multipliers and
/// `continue` starts the synchronized branch from it.
pub fn synchronized_orbit(model: &Physical, plan: &Plan) -> Vec<f64> {
    let n = model.n;
    let rest =
        InitialState { x: vec![0.0; n], vx: vec![0.0; n], y: vec![0.0; n], vy: vec![0.0; n] };
    let s0 = crate::physics::plan::initial_state(model, plan, Some(&rest));
    let settle = Plan { measure_periods: 2, ..plan.clone() };
    crate::physics::integrate::integrate::<f64>(model, &settle, &s0).final_state
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::floquet::period_map;
    use crate::physics::model::Physical;
    use crate::physics::plan::Plan;

    /// Newton from the state at rest converges on the synchronized orbit of the default ring
    /// (λ = −0.883, above λ_c), in a handful of evaluations after the shoot's 50 periods, and
    /// that orbit is a fixed point of the integrator: 200 periods more move it by under 1e-9 of
    /// its size.
    #[test]
    fn newton_finds_the_drive_periodic_orbit() {
        let p = Physical::default();
        let plan = Plan::default();
        for (transient, most) in [(0, MAX_ITERATIONS), (50, 10)] {
            let start = crate::physics::floquet::flow(&p, &plan, &[0.0; 12], 0..transient * 64);
            let (newton, m) = converge(&p, &plan, start);
            assert!(
                newton.evaluations <= most,
                "after {transient}: {} evaluations",
                newton.evaluations
            );
            check_orbit(&p, &plan, &newton.u, &m);
        }
    }

    fn converge(p: &Physical, plan: &Plan, start: Vec<f64>) -> (Newton, DMatrix<f64>) {
        let mut newton = Newton::new(start);
        while newton.evaluations < MAX_ITERATIONS {
            let (pu, m) = period_map(p, plan, &newton.u);
            let m = newton.needs_jacobian().then_some(m);
            match newton.take(&pu, m) {
                Outcome::Converged { m, .. } => return (newton, m),
                Outcome::Continue => {}
                Outcome::Failed => panic!("Newton failed at evaluation {}", newton.evaluations),
            }
        }
        panic!("no convergence in {MAX_ITERATIONS} evaluations");
    }

    fn check_orbit(p: &Physical, plan: &Plan, u: &[f64], m: &DMatrix<f64>) {
        // Its monodromy is that of the orbit: the Floquet pass's, to 1e-6.
        let direct = crate::physics::floquet::monodromy(p, plan, u);
        assert!((m - &direct).amax() < 1e-6 * direct.amax(), "{}", (m - &direct).amax());
        let later = crate::physics::floquet::flow(p, plan, u, 0..200 * 64);
        let moved = norm(&later.iter().zip(u).map(|(a, b)| a - b).collect::<Vec<_>>());
        assert!(moved < 1e-9 * norm(u), "moved {moved} of {}", norm(u));
        // Synchronized: the three gyroscopes' drive displacements are equal.
        assert!((u[0] - u[1]).abs() < 1e-9 * norm(u) && (u[1] - u[2]).abs() < 1e-9 * norm(u));
    }

    /// A linear map with one unstable direction: the direction found is that eigenvector, with
    /// the sign of the drift, and a drift with no component along it gives none.
    #[test]
    fn unstable_direction_is_the_eigenvector_on_the_drift_side() {
        let m = DMatrix::from_row_slice(3, 3, &[1.5, 0.0, 0.0, 0.0, 0.5, 0.2, 0.0, 0.0, 0.8]);
        let w = unstable_direction(&m, 1.5, &[-0.01, 1.0, 1.0]).expect("a component");
        assert!((w[0] + 1.0).abs() < 1e-12 && w[1].abs() < 1e-9 && w[2].abs() < 1e-9, "{w:?}");
        assert!(unstable_direction(&m, 1.5, &[0.0, 1.0, 1.0]).is_none());
    }
}
