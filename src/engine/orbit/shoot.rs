//! `transient = "shoot"`: each ring's steady state as the periodic orbit Newton finds after a
//! short transient, for a whole batch of rings on a backend at once (every Newton iteration of
//! every ring still iterating is one [`Integrator::period_maps`] call).
//!
//! Per ring:
//!
//! 1. `transient_periods` (default [`SHOOT_TRANSIENT_PERIODS`]) of plain integration on the
//!    backend, so that Newton starts near the orbit the ring is heading for.
//! 2. Newton on P(u) − u = 0 ([`Newton`]) from there, at most [`MAX_ITERATIONS`]
//!    evaluations; where it does not converge, [`RESHOOT_PERIODS`] more of integration from
//!    the shot's start and a new shot, at most [`MAX_RESHOOTS`] times.
//! 3. On the orbit found, the multipliers of its monodromy: every |μ| < 1, done. A real μ > 1 (a
//!    saddle: the synchronized orbit below λ_c, the (0, +s, −s) pattern) is left along its
//!    unstable direction on the side the ring was drifting to ([`unstable_direction`]), by a
//!    kick of [`KICKS`] times the orbit's scale, integrated [`KICK_PERIODS`] periods, and shot
//!    again; a bigger kick where Newton came back to the same saddle. A ring with no drift along
//!    the direction (an exactly symmetric start, which integration never takes off its
//!    subspace either) reports the saddle, as integration does.
//! 4. The window (`measure_periods`, default `windows`: one period per window) on the orbit,
//!    on the backend, and the multipliers of the last monodromy (no separate Floquet pass).
//!
//! A ring Newton does not settle (no convergence after its reshoots: a torus, chaos, a
//! fluttering unidirectional ring; an unstable orbit with a complex or negative leading
//! multiplier; kicks used up) integrates on from its last shot's start as `transient = "auto"`
//! does; a noisy ring (no periodic orbit) integrates a fixed transient; a ring of more than
//! [`MAX_N`] gyroscopes integrates as `auto` does from its start. Those measure at least
//! [`INTEGRATED_MEASURE`] periods.
//! Every ring's row says how it settled ([`Shooting`]).

use nalgebra::DMatrix;
use rayon::prelude::*;

use super::{norm, scale, unstable_direction, Newton, Outcome, MAX_ITERATIONS};
use crate::engine::backend::{gpu::Precision, Device, Integrator};
use crate::error::Error;
use crate::physics::floquet::{flow, leading_within, Floquet, Kind, REAL_TOL, REAL_TOL_F32};
use crate::physics::model::Physical;
use crate::physics::observables::{Observables, SettledBy, Shooting, Status};
use crate::physics::plan::{Plan, Transient};

pub use crate::physics::plan::SHOOT_TRANSIENT_PERIODS;

/// Kicks off a saddle, in units of its scale (`kick_scale`), tried in turn while Newton comes
/// back to the same saddle.
pub const KICKS: [f64; 4] = [0.03, 0.1, 0.3, 1.0];

/// Saddles a ring may be kicked off in all (each kick of [`KICKS`] counts).
pub const MAX_KICKS: u32 = 8;

/// Periods integrated after a kick before Newton starts again: at least [`KICK_PERIODS`], then
/// until the ring's change per period shrinks (past the fastest of its way off the saddle,
/// slowing down towards what it reaches), at most [`KICK_PERIODS_MAX`]; where the unstable
/// mode would not grow a hundredfold in that many, [`KICK_PERIODS`] (a weakly unstable saddle
/// relies on the size of the kick).
pub const KICK_PERIODS: u64 = 10;
pub const KICK_PERIODS_MAX: u64 = 200;

/// The most periods after a kick off a saddle of multiplier `mu` > 1 ([`KICK_PERIODS`]).
fn kick_periods(mu: f64) -> u64 {
    match mu.powf(KICK_PERIODS_MAX as f64) >= 100.0 {
        true => KICK_PERIODS_MAX,
        false => KICK_PERIODS,
    }
}

/// The largest ring that shoots: past it the monodromy's 4N + 1 columns and the LU of its
/// 4N × 4N cost more than integrating (measured: N = 32 0.35 and N = 64 0.68 of the fixed
/// 1000-period run's ring-steps, N = 16 0.20); a larger ring integrates as `auto` does.
pub const MAX_N: usize = 64;

/// The most bytes one batch's Newton state may hold (every ring iterating keeps M and an LU).
const BATCH_BYTES: usize = 1 << 28;

/// Periods integrated before a new shot where Newton did not converge, and how many times.
pub const RESHOOT_PERIODS: u64 = 100;
pub const MAX_RESHOOTS: u32 = 2;

/// The window of a ring that integrates instead: at least the fixed default's 100 periods (a
/// motion that is not periodic needs more than one period per window).
pub const INTEGRATED_MEASURE: u64 = 100;

/// The fixed transient of a noisy ring: at least the fixed default's 1000 periods.
pub const NOISY_TRANSIENT: u64 = 1000;

/// Two orbits found by Newton are the same when they differ by under this fraction of their
/// scale.
const SAME_ORBIT: f64 = 1e-6;

/// P(u) at a ring's iterate, and M there where it was computed.
type Evaluation = (Vec<f64>, Option<DMatrix<f64>>);

/// The state at the end of a ring's transient, or the row of a ring that diverged in it.
type TransientEnd = Result<Vec<f64>, Box<Observables>>;

/// Where one ring stands.
struct Ring {
    /// Newton on the current shot.
    newton: Newton,
    /// Where this shot started (the end of a transient or of a kick's periods).
    start: Vec<f64>,
    /// Evaluations of the period map over all shots.
    total: u32,
    /// Periods integrated before the window (transient and kicks), and ring-steps so far.
    periods: u64,
    ring_steps: f64,
    /// The saddle last left, the direction it was left along and the kick index used.
    saddle: Option<(Vec<f64>, Vec<f64>, usize)>,
    kicks: u32,
    reshoots: u32,
    state: State,
}

enum State {
    Newton,
    /// On an orbit: stable, or a saddle it has no drift to leave.
    Orbit {
        floquet: Floquet,
        residual: f64,
    },
    Integrate,
    Diverged(Box<Observables>),
}

/// The rows of `models` from `states` under a `transient = "shoot"` plan, in order: what
/// [`Integrator::run_rings`] gives for the other transients, with [`Observables::shooting`]
/// and, for every ring on an orbit, its multipliers (when `plan.floquet`).
pub fn run_rings(
    integrator: &dyn Integrator,
    plan: &Plan,
    models: &[Physical],
    states: &[Vec<f64>],
) -> Result<Vec<Observables>, Error> {
    assert_eq!(plan.transient, Transient::Shoot);
    let p = plan.steps_per_period as f64;
    let tolerance = match integrator.device() {
        Device::Gpu(_, Precision::F32) => REAL_TOL_F32,
        _ => REAL_TOL,
    };
    // Each ring iterating holds M and the LU of M − I: batches small enough to hold them.
    let per_ring = models.iter().map(|m| 16 * (4 * m.n) * (4 * m.n)).max().unwrap_or(1);
    let group = (BATCH_BYTES / per_ring).max(1);
    if models.len() > group {
        let mut out = Vec::with_capacity(models.len());
        for (ms, ss) in models.chunks(group).zip(states.chunks(group)) {
            out.extend(run_rings(integrator, plan, ms, ss)?);
        }
        return Ok(out);
    }
    let mut out: Vec<Option<Observables>> = vec![None; models.len()];

    // Rings past MAX_N: integrated as `auto` does, from the start (Newton would cost more).
    let (large, small): (Vec<usize>, Vec<usize>) =
        (0..models.len()).partition(|&i| models[i].n > MAX_N && models[i].noise_d == 0.0);
    if !large.is_empty() {
        let ms: Vec<Physical> = large.iter().map(|&i| models[i].clone()).collect();
        let ss: Vec<Vec<f64>> = large.iter().map(|&i| states[i].clone()).collect();
        for (&i, (o, steps)) in large.iter().zip(integrate_as_auto(integrator, plan, &ms, &ss)?) {
            out[i] = Some(integrated(o, 0, steps));
        }
    }

    // Noisy rings have no periodic orbit: a fixed transient, as `fixed` integrates them.
    let (noisy, clean): (Vec<usize>, Vec<usize>) =
        small.into_iter().partition(|&i| models[i].noise_d > 0.0);
    if !noisy.is_empty() {
        let fixed = Plan {
            transient: Transient::Fixed,
            transient_periods: plan.transient_periods.max(NOISY_TRANSIENT),
            measure_periods: plan.measure_periods.max(INTEGRATED_MEASURE),
            ..plan.clone()
        };
        let ms: Vec<Physical> = noisy.iter().map(|&i| models[i].clone()).collect();
        let ss: Vec<Vec<f64>> = noisy.iter().map(|&i| states[i].clone()).collect();
        for (&i, o) in noisy.iter().zip(integrator.run_rings(&fixed, &ms, &ss)?) {
            let steps = (fixed.transient_periods + fixed.measure_periods) as f64 * p;
            out[i] = Some(integrated(o, 0, steps));
        }
    }

    // 1. The transient.
    let ms: Vec<Physical> = clean.iter().map(|&i| models[i].clone()).collect();
    let ends = transient(integrator, plan, &ms, clean.iter().map(|&i| &states[i][..]))?;
    let mut rings: Vec<Ring> = ends
        .into_iter()
        .map(|end| {
            let ring_steps = plan.transient_periods as f64 * p;
            let (u, state) = match end {
                Ok(u) => (u, State::Newton),
                Err(o) => (Vec::new(), State::Diverged(o)),
            };
            Ring {
                start: u.clone(),
                newton: Newton::new(u),
                total: 0,
                periods: plan.transient_periods,
                ring_steps,
                saddle: None,
                kicks: 0,
                reshoots: 0,
                state,
            }
        })
        .collect();

    // 2 and 3. Newton, batched over the rings still iterating.
    loop {
        let active: Vec<usize> =
            (0..rings.len()).filter(|&k| matches!(rings[k].state, State::Newton)).collect();
        if active.is_empty() {
            break;
        }
        let (full, chord): (Vec<usize>, Vec<usize>) =
            active.into_iter().partition(|&k| rings[k].newton.needs_jacobian());
        // The rings that need M: the backend's period maps; the others P alone, in f64 here.
        let fm: Vec<Physical> = full.iter().map(|&k| ms[k].clone()).collect();
        let fu: Vec<&[f64]> = full.iter().map(|&k| &rings[k].newton.u[..]).collect();
        let maps = integrator.period_maps(plan, &fm, &fu)?;
        let period = plan.steps_per_period as u64;
        let mut flows: Vec<Vec<f64>> = Vec::new();
        integrator.in_pool(&mut || {
            flows = chord
                .par_iter()
                .map(|&k| flow(&ms[k], plan, &rings[k].newton.u, 0..period))
                .collect();
        });
        // Each ring takes its evaluation (its Newton step, the multipliers of an orbit found,
        // a kick off a saddle) on its own: in parallel.
        let mut taken: Vec<Option<Evaluation>> = Vec::new();
        taken.resize_with(rings.len(), || None);
        for (&k, (pu, m)) in full.iter().zip(maps) {
            taken[k] = Some((pu, Some(m)));
        }
        for (&k, pu) in chord.iter().zip(flows) {
            taken[k] = Some((pu, None));
        }
        let mut taken = Some(taken);
        integrator.in_pool(&mut || {
            let Some(taken) = taken.take() else { return };
            rings.par_iter_mut().zip(taken).zip(&ms).for_each(|((ring, taken), model)| {
                let Some((pu, m)) = taken else { return };
                let columns = if m.is_some() { 4 * model.n + 1 } else { 1 };
                ring.ring_steps += columns as f64 * p;
                ring.total += 1;
                match ring.newton.take(&pu, m) {
                    Outcome::Converged { residual, m } => {
                        on_orbit(ring, model, plan, &m, residual, tolerance)
                    }
                    Outcome::Continue
                        if ring.newton.evaluations < MAX_ITERATIONS
                            && !crate::physics::plan::out_of_bounds(&ring.newton.u) => {}
                    _ => reshoot(ring, model, plan),
                }
            });
        });
    }

    // 4. The window on each orbit found.
    let on: Vec<usize> =
        (0..rings.len()).filter(|&k| matches!(rings[k].state, State::Orbit { .. })).collect();
    let window = Plan { transient: Transient::Fixed, transient_periods: 0, ..plan.clone() };
    let om: Vec<Physical> = on.iter().map(|&k| ms[k].clone()).collect();
    let os: Vec<Vec<f64>> = on.iter().map(|&k| rings[k].newton.u.clone()).collect();
    for (&k, o) in on.iter().zip(integrator.run_rings(&window, &om, &os)?) {
        let ring = &rings[k];
        let State::Orbit { floquet, residual } = ring.state else { unreachable!() };
        let mut o = o.after_transient(ring.periods, true);
        if plan.floquet {
            o.floquet = Some(floquet).filter(Floquet::is_known);
        }
        o.shooting = Some(Shooting {
            by: SettledBy::Shoot,
            newton_iterations: ring.total,
            residual,
            ring_steps: ring.ring_steps + (plan.measure_periods as f64) * p,
        });
        out[clean[k]] = Some(o);
    }

    // The rings Newton did not settle integrate on, as `auto` does.
    let off: Vec<usize> =
        (0..rings.len()).filter(|&k| matches!(rings[k].state, State::Integrate)).collect();
    let fm: Vec<Physical> = off.iter().map(|&k| ms[k].clone()).collect();
    let fs: Vec<Vec<f64>> = off.iter().map(|&k| rings[k].start.clone()).collect();
    for (&k, (o, steps)) in off.iter().zip(integrate_as_auto(integrator, plan, &fm, &fs)?) {
        let ring = &rings[k];
        let mut o = integrated(o, ring.periods, ring.ring_steps + steps);
        if let Some(s) = &mut o.shooting {
            s.newton_iterations = ring.total;
        }
        out[clean[k]] = Some(o);
    }
    for (k, ring) in rings.into_iter().enumerate() {
        if let State::Diverged(o) = ring.state {
            out[clean[k]] = Some(integrated(*o, 0, ring.ring_steps));
        }
    }
    Ok(out.into_iter().map(|o| o.expect("every ring has its row")).collect())
}

/// `models` from `starts` integrated as `transient = "auto"` does, with a window of at least
/// [`INTEGRATED_MEASURE`] periods: each row with the ring-steps its run took.
fn integrate_as_auto(
    integrator: &dyn Integrator,
    plan: &Plan,
    models: &[Physical],
    starts: &[Vec<f64>],
) -> Result<Vec<(Observables, f64)>, Error> {
    let auto = Plan {
        transient: Transient::Auto,
        measure_periods: plan.measure_periods.max(INTEGRATED_MEASURE),
        ..plan.clone()
    };
    let p = plan.steps_per_period as f64;
    Ok(integrator
        .run_rings(&auto, models, starts)?
        .into_iter()
        .map(|o| {
            let periods = match o.status {
                Status::Ok => o.transient_periods + auto.measure_periods,
                _ => o.diverged_period.unwrap_or(0),
            };
            (o, periods as f64 * p)
        })
        .collect())
}

/// The row of a ring that integrated, after `before` periods of a transient that ran before
/// its run.
fn integrated(o: Observables, before: u64, ring_steps: f64) -> Observables {
    let mut o = match o.status {
        Status::Ok => {
            let (t, settled) = (o.transient_periods + before, o.settled);
            o.after_transient(t, settled)
        }
        _ => Observables { diverged_period: o.diverged_period.map(|d| d + before), ..o },
    };
    o.shooting = Some(Shooting {
        by: SettledBy::Integrate,
        newton_iterations: 0,
        residual: f64::NAN,
        ring_steps,
    });
    o
}

/// The end of each ring's transient of `plan.transient_periods` from `states` (a period
/// start): the state, or the row of a ring that diverged in it.
fn transient<'a>(
    integrator: &dyn Integrator,
    plan: &Plan,
    models: &[Physical],
    states: impl Iterator<Item = &'a [f64]>,
) -> Result<Vec<TransientEnd>, Error> {
    let states: Vec<Vec<f64>> = states.map(<[f64]>::to_vec).collect();
    let t = plan.transient_periods;
    if t < 2 {
        // Shorter than the backend's shortest run (a window of two periods): here, in f64.
        let steps = t * plan.steps_per_period as u64;
        return Ok(models
            .iter()
            .zip(&states)
            .map(|(m, s)| Ok(flow(m, plan, s, 0..steps)))
            .collect());
    }
    // The backend's run of t − 2 periods and a window of 2: its final state is t periods on.
    let run = Plan {
        transient: Transient::Fixed,
        transient_periods: t - 2,
        measure_periods: 2,
        windows: 2,
        floquet: false,
        ..plan.clone()
    };
    Ok(integrator
        .run_rings(&run, models, &states)?
        .into_iter()
        .map(|o| match o.status {
            Status::Ok => Ok(o.final_state),
            _ => Err(Box::new(o)),
        })
        .collect())
}

/// Newton did not converge from where ring `ring`'s shot started (too far from the orbit after
/// the transient or a kick): [`RESHOOT_PERIODS`] more of integration from there and a new
/// shot, at most [`MAX_RESHOOTS`] times; then it integrates.
fn reshoot(ring: &mut Ring, model: &Physical, plan: &Plan) {
    if ring.reshoots >= MAX_RESHOOTS {
        ring.state = State::Integrate;
        return;
    }
    let period = plan.steps_per_period as u64;
    let start = flow(model, plan, &ring.start, 0..RESHOOT_PERIODS * period);
    ring.reshoots += 1;
    ring.periods += RESHOOT_PERIODS;
    ring.ring_steps += (RESHOOT_PERIODS * period) as f64;
    if crate::physics::plan::out_of_bounds(&start) {
        ring.state = State::Integrate;
        return;
    }
    ring.newton = Newton::new(start.clone());
    ring.start = start;
}

/// Ring `ring` has converged on an orbit with monodromy `m`: done if stable or on a saddle it
/// cannot leave, else kicked off the saddle and shot again, or integrated.
fn on_orbit(
    ring: &mut Ring,
    model: &Physical,
    plan: &Plan,
    m: &DMatrix<f64>,
    residual: f64,
    tol: f64,
) {
    let floquet = leading_within(m.clone(), tol);
    let stable = !floquet.is_known() || floquet.max_abs < 1.0;
    if stable {
        ring.state = State::Orbit { floquet, residual };
        return;
    }
    if floquet.kind != Kind::RealPositive || ring.kicks >= super::shoot::MAX_KICKS {
        // Off onto a torus or a period doubling, or kicked too often: integration decides.
        ring.state = State::Integrate;
        return;
    }
    let s = scale(&ring.newton.u);
    // Back on the saddle just left: kick harder along the same direction.
    let again = ring.saddle.as_ref().filter(|(saddle, _, _)| {
        norm(&saddle.iter().zip(&ring.newton.u).map(|(a, b)| a - b).collect::<Vec<_>>())
            < SAME_ORBIT * s
    });
    let (direction, kick) = match again {
        Some((_, w, k)) if k + 1 < KICKS.len() => (w.clone(), k + 1),
        Some(_) => {
            ring.state = State::Integrate;
            return;
        }
        None => {
            let d: Vec<f64> = ring.start.iter().zip(&ring.newton.u).map(|(a, b)| a - b).collect();
            match unstable_direction(m, floquet.leading.0, &d) {
                Some(w) => (w, 0),
                None => {
                    // No drift along it: the ring stays on the saddle, as integration keeps it.
                    ring.state = State::Orbit { floquet, residual };
                    return;
                }
            }
        }
    };
    let size = KICKS[kick] * kick_scale(&ring.newton.u, model.n);
    let kicked: Vec<f64> =
        ring.newton.u.iter().zip(&direction).map(|(a, w)| a + size * w).collect();
    let (most, period) = (kick_periods(floquet.leading.0), plan.steps_per_period as u64);
    let (mut start, mut periods, mut last) = (kicked, 0, 0.0);
    while periods < most {
        let next = flow(model, plan, &start, 0..period);
        let moved = norm(&next.iter().zip(&start).map(|(a, b)| a - b).collect::<Vec<_>>());
        start = next;
        periods += 1;
        // Past the fastest of its way off the saddle: slowing down towards what it reaches.
        if (periods >= KICK_PERIODS && moved < last) || crate::physics::plan::out_of_bounds(&start)
        {
            break;
        }
        last = moved;
    }
    ring.saddle = Some((ring.newton.u.clone(), direction, kick));
    ring.kicks += 1;
    ring.periods += periods;
    ring.ring_steps += (periods * period) as f64;
    let out = crate::physics::plan::out_of_bounds(&start);
    ring.newton = Newton::new(start.clone());
    ring.start = start;
    if out {
        ring.state = State::Integrate;
    }
}

/// The scale a kick off the orbit `u` of a ring of `n` is measured in: the largest spread of
/// the drive displacements between gyroscopes (a buckled orbit's), at least 1e-1 of max |u| (a
/// synchronized one's, which has none).
fn kick_scale(u: &[f64], n: usize) -> f64 {
    let x = &u[..n];
    let spread =
        x.iter().fold(f64::MIN, |m, v| m.max(*v)) - x.iter().fold(f64::MAX, |m, v| m.min(*v));
    spread.max(1e-1 * scale(u))
}
