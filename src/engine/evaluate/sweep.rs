//! Continuation sweeps along the last axis of a grid: every point starts from the final state
//! of its neighbour, walking the axis up (first to last value) or down, so that hysteresis
//! (two stable states over the same parameters) shows as rows that differ between the sweeps.
//!
//! Each point after the first also gets the seeded displacement of a fresh start added (a kick
//! of `perturbation` · L): a synchronized ring is symmetric to the last bit and would otherwise
//! stay synchronized where that state is unstable. Each row runs in sequence; the rows of the
//! other axes run side by side, in one batch per step, on whatever backend is given.
//!
//! Under `transient = "shoot"` a carried point needs no transient: Newton starts from the
//! previous point's orbit (plus the kick) and follows its branch; the first point of a row,
//! and one after a diverged point, shoot from a fresh start after the plan's transient.

use std::ops::Range;

use super::{add_floquet, run_rings, summarize};
use crate::engine::backend::Integrator;
use crate::error::Error;
use crate::grid::Grid;
use crate::physics::model::Physical;
use crate::physics::observables::{Observables, Status};
use crate::physics::plan::{initial_state, Plan, Sweep, Transient};

/// [`super::points`] of a sweep (one realization): with `initial_conditions = K > 1` the grid
/// is swept K times, start r from [`Plan::start_seed`]`(0, r)`; the rows are those of start 0
/// with the class counts of all K, and the Floquet multipliers of start 0's orbits.
pub fn points(
    integrator: &dyn Integrator,
    grid: &Grid,
    range: Range<usize>,
) -> Result<Vec<Observables>, Error> {
    let plan = &grid.plan;
    let mut runs: Vec<Vec<Observables>> = vec![Vec::new(); range.len()];
    for r in 0..plan.initial_conditions.max(1) {
        let start = Plan { seed: plan.start_seed(0, r), ..plan.clone() };
        let all = run(integrator, grid, &start)?;
        let mut rows = all[range.clone()].to_vec();
        if plan.floquet && r == 0 {
            add_floquet(integrator, grid, range.start, &mut rows)?;
        }
        for (p, o) in runs.iter_mut().zip(rows) {
            p.push(o);
        }
    }
    Ok(runs.iter().map(|r| summarize(plan, r)).collect())
}

/// The dimensionless state of `from` expressed in the scales of `to` (x = X L, v = V L w0).
fn rescale(state: &[f64], from: &Physical, to: &Physical) -> Vec<f64> {
    let (a, b) = (from.scales(), to.scales());
    let n = from.n;
    state
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let is_velocity = (n..2 * n).contains(&i) || (3 * n..4 * n).contains(&i);
            let (ws, wt) = if is_velocity { (a.w0, b.w0) } else { (1.0, 1.0) };
            v * a.length * ws / (b.length * wt)
        })
        .collect()
}

/// Every point of `grid`, in grid order, each row of the last axis swept in the grid's
/// direction with the seeds of `plan`: step k of the sweep runs point k of every row in one
/// batch, each from the final state of its row's previous point.
pub fn run(
    integrator: &dyn Integrator,
    grid: &Grid,
    plan: &Plan,
) -> Result<Vec<Observables>, Error> {
    let direction = plan.sweep;
    let last = grid.axes.last().map_or(1, |a| a.steps);
    let rows = grid.len() / last;
    let order: Vec<usize> = match direction {
        Sweep::Down => (0..last).rev().collect(),
        _ => (0..last).collect(),
    };
    let mut out: Vec<Option<Observables>> = vec![None; grid.len()];
    let mut carried: Vec<Option<(Physical, Vec<f64>)>> = vec![None; rows];
    for k in order {
        let models: Vec<Physical> = (0..rows).map(|r| grid.point(r * last + k).model).collect();
        let starts: Vec<(bool, Vec<f64>)> = models
            .iter()
            .zip(&carried)
            .map(|(model, carried)| match (carried, direction) {
                // The carried state plus the seeded kick: a synchronized ring is symmetric to
                // the last bit and would stay so even where that is unstable.
                (Some((prev, state)), Sweep::Up | Sweep::Down) => {
                    let kick = initial_state(model, plan, None);
                    let s = rescale(state, prev, model);
                    (true, s.iter().zip(&kick).map(|(a, b)| a + b).collect())
                }
                _ => (false, initial_state(model, plan, grid.initial.as_ref())),
            })
            .collect();
        let observed = match plan.transient {
            Transient::Shoot => {
                // Carried rings shoot at once from the previous orbit; fresh ones after the
                // transient.
                let on = Plan { transient_periods: 0, ..plan.clone() };
                let mut observed: Vec<Option<Observables>> = vec![None; rows];
                for (carry, p) in [(true, &on), (false, plan)] {
                    let pick: Vec<usize> = (0..rows).filter(|&r| starts[r].0 == carry).collect();
                    let ms: Vec<Physical> = pick.iter().map(|&r| models[r].clone()).collect();
                    let ss: Vec<Vec<f64>> = pick.iter().map(|&r| starts[r].1.clone()).collect();
                    for (&r, o) in pick.iter().zip(run_rings(integrator, p, &ms, &ss)?) {
                        observed[r] = Some(o);
                    }
                }
                observed.into_iter().map(|o| o.expect("every ring runs")).collect()
            }
            _ => {
                let states: Vec<Vec<f64>> = starts.into_iter().map(|(_, s)| s).collect();
                integrator.run_rings(plan, &models, &states)?
            }
        };
        for (r, (o, model)) in observed.into_iter().zip(models).enumerate() {
            // A diverged point hands nothing on: the next starts afresh.
            carried[r] = (o.status == Status::Ok).then(|| (model, o.final_state.clone()));
            out[r * last + k] = Some(o);
        }
    }
    Ok(out.into_iter().map(|o| o.expect("every point is swept")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rescaling_keeps_the_si_state() {
        let a = Physical::default();
        let b = Physical { a_d: 2e-3, mass: 2e-9, ..Physical::default() };
        let s = vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0];
        let t = rescale(&s, &a, &b);
        let (sa, sb) = (a.scales(), b.scales());
        assert!((t[0] * sb.length - s[0] * sa.length).abs() < 1e-15);
        assert!((t[4] * sb.length * sb.w0 - s[4] * sa.length * sa.w0).abs() < 1e-12);
    }
}
