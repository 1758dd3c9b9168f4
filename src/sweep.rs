//! Continuation sweeps along the last axis of a grid: every point starts from the final state
//! of its neighbour, walking the axis up (first to last value) or down, so that hysteresis
//! (two stable states over the same parameters) shows as rows that differ between the sweeps.
//!
//! Each point after the first also gets the seeded displacement of a fresh start added (a kick
//! of `perturbation` · L): a synchronized ring is symmetric to the last bit and would otherwise
//! stay synchronized where that state is unstable. Sweeps run on the CPU reference integrator
//! (f64), the rows of the other axes in parallel, each row in sequence.

use rayon::prelude::*;

use crate::grid::Grid;
use crate::integration::{initial_state, integrate};
use crate::model::Physical;
use crate::observables::{Observables, Status};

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

/// Every point of `grid`, in grid order, each row of the last axis swept in `direction`.
pub fn run(grid: &Grid, direction: Sweep) -> Vec<Observables> {
    let last = grid.axes.last().map_or(1, |a| a.steps);
    let rows = grid.len() / last;
    let per_row: Vec<Vec<Observables>> = (0..rows)
        .into_par_iter()
        .map(|r| {
            let order: Vec<usize> = match direction {
                Sweep::Down => (0..last).rev().collect(),
                _ => (0..last).collect(),
            };
            let mut out: Vec<Option<Observables>> = vec![None; last];
            let mut carried: Option<(Physical, Vec<f64>)> = None;
            for k in order {
                let model = grid.point(r * last + k).model;
                let seeded = initial_state(&model, &grid.integration, grid.initial.as_ref());
                let start = match (&carried, direction) {
                    // The carried state plus the seeded kick: a synchronized ring is symmetric
                    // to the last bit and would stay so even where that is unstable.
                    (Some((prev, state)), Sweep::Up | Sweep::Down) => {
                        let kick = initial_state(&model, &grid.integration, None);
                        rescale(state, prev, &model).iter().zip(&kick).map(|(a, b)| a + b).collect()
                    }
                    _ => seeded,
                };
                let o = integrate::<f64>(&model, &grid.integration, &start);
                // A diverged point hands nothing on: the next starts afresh.
                carried = (o.status == Status::Ok).then(|| (model, o.final_state.clone()));
                out[k] = Some(o);
            }
            out.into_iter().map(Option::unwrap).collect()
        })
        .collect();
    per_row.into_iter().flatten().collect()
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
