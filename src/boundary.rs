//! The critical coupling λ_c where the synchronized state loses stability, for every
//! combination of the other axes of a grid: bisection on the leading Floquet multiplier of the
//! synchronized orbit.
//!
//! The synchronized orbit does not depend on λ (the diffusive coupling vanishes on it), so it
//! is integrated once per row, from an exactly symmetric start (which stays exactly symmetric
//! in floating point, also where the orbit is unstable); each bisection step then costs one
//! period of the variational equations around it.

use crate::floquet::{self, Floquet, Kind};
use crate::grid::{Axis, Grid, Param};
use crate::integration::{integrate, InitialState, Integration};
use crate::model::Physical;

/// One row of the locus.
#[derive(Clone, Debug, PartialEq)]
pub struct Crossing {
    /// Values of the other axes, in axis order.
    pub coords: Vec<f64>,
    /// λ where max |μ| of the synchronized orbit crosses 1; NaN when it does not in the range.
    pub lambda_c: f64,
    /// Width of the final bracket.
    pub bracket_width: f64,
    /// The leading multiplier on the unstable side of the crossing.
    pub kind: Option<Kind>,
    /// −(κ + 3μ⟨x²⟩) / σ_max with ⟨x²⟩ of the synchronized orbit and σ_max the largest
    /// eigenvalue of the ring's negative Laplacian (bidirectional rings only).
    pub linear_estimate: f64,
}

/// The synchronized orbit of `model`: its state at a period start after the transient.
pub fn synchronized_orbit(model: &Physical, plan: &Integration) -> Vec<f64> {
    let n = model.n;
    let rest =
        InitialState { x: vec![0.0; n], vx: vec![0.0; n], y: vec![0.0; n], vy: vec![0.0; n] };
    let s0 = crate::integration::initial_state(model, plan, Some(&rest));
    let settle = Integration { measure_periods: 2, ..plan.clone() };
    integrate::<f64>(model, &settle, &s0).final_state
}

/// Largest eigenvalue of −L for the ring's coupling stencil L (bidirectional): 4 sin²(πq/N)
/// maximized over the Fourier modes q.
pub fn sigma_max(n: usize) -> f64 {
    (0..n)
        .map(|q| 4.0 * (std::f64::consts::PI * q as f64 / n as f64).sin().powi(2))
        .fold(0.0, f64::max)
}

fn mean_square_x(model: &Physical, plan: &Integration, orbit: &[f64]) -> f64 {
    let g = Integration { transient_periods: 0, measure_periods: 2, ..plan.clone() };
    let o = integrate::<f64>(model, &g, orbit);
    // RMS² of x_1 = mean² + amp²/2 for a sinusoid; use the lock-in values of the orbit.
    o.mean_x[0].powi(2) + o.amp_x[0].powi(2) / 2.0
}

/// Bisect λ in [lo, hi] for one row (`model` has every other parameter set).
pub fn locate(model: &Physical, plan: &Integration, lo: f64, hi: f64, tol: f64) -> Crossing {
    let orbit = synchronized_orbit(model, plan);
    let at = |lambda: f64| -> Floquet {
        floquet::floquet(&Physical { lambda, ..model.clone() }, plan, &orbit)
    };
    let unstable = |f: &Floquet| f.max_abs > 1.0;
    let (mut a, mut b) = (lo, hi);
    let (fa, fb) = (at(a), at(b));
    let ms = if orbit.is_empty() { f64::NAN } else { mean_square_x(model, plan, &orbit) };
    let linear_estimate = match model.coupling {
        crate::model::Coupling::Bidirectional => {
            -(model.stiffness + 3.0 * model.cubic * ms) / sigma_max(model.n)
        }
        crate::model::Coupling::Unidirectional => f64::NAN,
    };
    if orbit.is_empty() || unstable(&fa) == unstable(&fb) {
        return Crossing {
            coords: vec![],
            lambda_c: f64::NAN,
            bracket_width: f64::NAN,
            kind: None,
            linear_estimate,
        };
    }
    let a_unstable = unstable(&fa);
    let mut kind = if a_unstable { fa.kind } else { fb.kind };
    while b - a > tol {
        let mid = 0.5 * (a + b);
        let fm = at(mid);
        if unstable(&fm) == a_unstable {
            a = mid;
            if a_unstable {
                kind = fm.kind;
            }
        } else {
            b = mid;
            if !a_unstable {
                kind = fm.kind;
            }
        }
    }
    Crossing {
        coords: vec![],
        lambda_c: 0.5 * (a + b),
        bracket_width: b - a,
        kind: Some(kind),
        linear_estimate,
    }
}

/// λ_c for every combination of the axes other than `lambda` (whose range brackets the search),
/// to the grid's `[boundary] tolerance`.
pub fn locus(grid: &Grid) -> Result<(Vec<&Axis>, Vec<Crossing>), String> {
    let tol = grid.boundary_tolerance;
    let Some(lam) = grid.axes.iter().position(|a| a.param == Param::Lambda) else {
        return Err("--along lambda: the grid has no `lambda` axis to bracket the search".into());
    };
    if grid.base.masses.is_some() {
        return Err(
            "the synchronized orbit exists only for identical gyroscopes: remove `masses`".into()
        );
    }
    let axis = &grid.axes[lam];
    let (lo, hi) = (axis.from.min(axis.to), axis.from.max(axis.to));
    let others: Vec<&Axis> = grid.axes.iter().filter(|a| a.param != Param::Lambda).collect();
    let rows: usize = others.iter().map(|a| a.steps).product();
    use rayon::prelude::*;
    let crossings = (0..rows)
        .into_par_iter()
        .map(|mut r| {
            let mut coords = vec![0.0; others.len()];
            for (k, a) in others.iter().enumerate().rev() {
                coords[k] = a.value(r % a.steps);
                r /= a.steps;
            }
            let mut model = grid.base.clone();
            for (a, &v) in others.iter().zip(&coords) {
                a.param.set(&mut model, v);
            }
            Crossing { coords, ..locate(&model, &grid.integration, lo, hi, tol) }
        })
        .collect();
    Ok((others, crossings))
}
