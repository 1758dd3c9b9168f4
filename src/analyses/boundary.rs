//! The critical coupling λ_c where the synchronized state loses stability, for every
//! combination of the other axes of a grid: bisection on the leading Floquet multiplier of the
//! synchronized orbit.
//!
//! The synchronized orbit does not depend on λ (the diffusive coupling vanishes on it), so it
//! is integrated once per row, from an exactly symmetric start (which stays exactly symmetric
//! in floating point, also where the orbit is unstable); each bisection step then costs one
//! period of the variational equations around it.

use crate::engine::backend::cpu::CpuBackend;
use crate::engine::backend::Integrator;
use crate::engine::orbit::synchronized_orbit;
use crate::error::{Error, GridError};
use crate::grid::{Axis, Grid, Param};
use crate::output::{cell, Table};
use crate::physics::floquet::{Floquet, Kind};
use crate::physics::integrate::integrate;
use crate::physics::model::{Coupling, Physical};
use crate::physics::plan::Plan;

/// One row of the locus.
#[derive(Clone, Debug, PartialEq)]
pub struct Crossing {
    /// Values of the other axes, in axis order.
    pub coords: Vec<f64>,
    /// λ (or the parameter bisected) where max |μ| of the synchronized orbit crosses 1; NaN
    /// when it does not in the range.
    pub lambda_c: f64,
    /// Width of the final bracket.
    pub bracket_width: f64,
    /// The leading multiplier on the unstable side of the crossing.
    pub kind: Option<Kind>,
    /// −(κ + 3μ⟨x²⟩) / σ_max with ⟨x²⟩ of the synchronized orbit and σ_max the largest
    /// eigenvalue of the ring's negative Laplacian (bidirectional rings only).
    pub linear_estimate: f64,
}

/// Largest eigenvalue of −L for the ring's coupling stencil L (bidirectional): 4 sin²(πq/N)
/// maximized over the Fourier modes q.
pub fn sigma_max(n: usize) -> f64 {
    (0..n)
        .map(|q| 4.0 * (std::f64::consts::PI * q as f64 / n as f64).sin().powi(2))
        .fold(0.0, f64::max)
}

fn mean_square_x(model: &Physical, plan: &Plan, orbit: &[f64]) -> f64 {
    let g = Plan { transient_periods: 0, measure_periods: 2, ..plan.clone() };
    let o = integrate::<f64>(model, &g, orbit);
    // RMS² of x_1 = mean² + amp²/2 for a sinusoid; use the lock-in values of the orbit.
    o.mean_x[0].powi(2) + o.amp_x[0].powi(2) / 2.0
}

/// Bisect λ in [lo, hi] for every model (each with every other parameter set) at once: all
/// rows take the same steps, so each step is one batch for `eval`.
pub fn locate_all(
    models: &[Physical],
    plan: &Plan,
    lo: f64,
    hi: f64,
    tol: f64,
    integrator: &dyn Integrator,
) -> Result<Vec<Crossing>, Error> {
    locate_along(models, plan, Param::Lambda, (lo, hi), tol, integrator)
}

/// [`locate_all`] along any model parameter `param` in `[lo, hi]`. Along λ the synchronized
/// orbit is integrated once per row; along another parameter, which moves it, again at every
/// bisection step (on the CPU threads).
pub fn locate_along(
    models: &[Physical],
    plan: &Plan,
    param: Param,
    (lo, hi): (f64, f64),
    tol: f64,
    integrator: &dyn Integrator,
) -> Result<Vec<Crossing>, Error> {
    use rayon::prelude::*;
    let orbits: Vec<Vec<f64>> = models.par_iter().map(|m| synchronized_orbit(m, plan)).collect();
    let rows = models.len();
    let at = |values: &[f64]| -> Result<Vec<Floquet>, Error> {
        let ms: Vec<Physical> = models
            .iter()
            .zip(values)
            .map(|(m, &v)| {
                let mut m = m.clone();
                param.set(&mut m, v);
                m
            })
            .collect();
        let moved: Vec<Vec<f64>> = match param {
            Param::Lambda => Vec::new(),
            _ => ms.par_iter().map(|m| synchronized_orbit(m, plan)).collect(),
        };
        let orbits = if moved.is_empty() { &orbits } else { &moved };
        let zeros = vec![0.0; 4 * models.first().map_or(0, |m| m.n)];
        let states: Vec<&[f64]> =
            orbits.iter().map(|o| if o.is_empty() { &zeros[..] } else { &o[..] }).collect();
        integrator.multipliers(plan, &ms, &states)
    };
    let unstable = |f: &Floquet| f.max_abs > 1.0;
    let (mut a, mut b) = (vec![lo; rows], vec![hi; rows]);
    let (fa, fb) = (at(&a)?, at(&b)?);
    let a_unstable: Vec<bool> = fa.iter().map(unstable).collect();
    let crossing: Vec<bool> =
        (0..rows).map(|r| !orbits[r].is_empty() && unstable(&fa[r]) != unstable(&fb[r])).collect();
    let mut kind: Vec<Kind> =
        (0..rows).map(|r| if a_unstable[r] { fa[r].kind } else { fb[r].kind }).collect();
    let mut width = hi - lo;
    while width > tol {
        let mid: Vec<f64> = (0..rows).map(|r| 0.5 * (a[r] + b[r])).collect();
        let fm = at(&mid)?;
        for r in 0..rows {
            if unstable(&fm[r]) == a_unstable[r] {
                a[r] = mid[r];
            } else {
                b[r] = mid[r];
            }
            if unstable(&fm[r]) {
                kind[r] = fm[r].kind;
            }
        }
        width *= 0.5;
    }
    Ok((0..rows)
        .map(|r| {
            let model = &models[r];
            let linear_estimate = match (model.coupling, orbits[r].is_empty()) {
                (Coupling::Bidirectional, false) if param == Param::Lambda => {
                    let ms = mean_square_x(model, plan, &orbits[r]);
                    -(model.stiffness + 3.0 * model.cubic * ms) / sigma_max(model.n)
                }
                _ => f64::NAN,
            };
            if crossing[r] {
                Crossing {
                    coords: vec![],
                    lambda_c: 0.5 * (a[r] + b[r]),
                    bracket_width: b[r] - a[r],
                    kind: Some(kind[r]),
                    linear_estimate,
                }
            } else {
                Crossing {
                    coords: vec![],
                    lambda_c: f64::NAN,
                    bracket_width: f64::NAN,
                    kind: None,
                    linear_estimate,
                }
            }
        })
        .collect())
}

/// Bisect λ in [lo, hi] for one row on the CPU (`model` has every other parameter set).
pub fn locate(model: &Physical, plan: &Plan, lo: f64, hi: f64, tol: f64) -> Crossing {
    let cpu = CpuBackend::new(rayon::current_num_threads()).expect("a CPU thread pool");
    locate_all(std::slice::from_ref(model), plan, lo, hi, tol, &cpu)
        .expect("the CPU backend does not fail")
        .remove(0)
}

/// λ_c for every combination of the axes other than `lambda` (whose range brackets the search),
/// to the grid's `[boundary] tolerance`, multipliers from `integrator`. A grid without a
/// `lambda` axis, or with unequal gyroscopes, is refused with the key at fault.
pub fn locus<'g>(
    grid: &'g Grid,
    integrator: &dyn Integrator,
) -> Result<(Vec<&'g Axis>, Vec<Crossing>), BoundaryError> {
    locus_along(grid, Param::Lambda, integrator)
}

/// [`locus`] along any continuous model parameter `param`, whose axis brackets the search.
pub fn locus_along<'g>(
    grid: &'g Grid,
    param: Param,
    integrator: &dyn Integrator,
) -> Result<(Vec<&'g Axis>, Vec<Crossing>), BoundaryError> {
    let tol = grid.boundary_tolerance;
    let Some(lam) = grid.axes.iter().position(|a| a.param == param) else {
        return Err(BoundaryError::Grid(GridError::key(
            "axes",
            format!("the grid has no `{}` axis to bracket the search", param.key()),
        )));
    };
    let spread =
        grid.base.mass_spread != 0.0 || grid.axes.iter().any(|a| a.param == Param::MassSpread);
    if grid.base.masses.is_some() || spread {
        let key = if grid.base.masses.is_some() { "model.masses" } else { "model.mass_spread" };
        return Err(BoundaryError::Grid(GridError::key(
            key,
            "the synchronized orbit exists only for identical gyroscopes: remove `masses` and `mass_spread`",
        )));
    }
    let axis = &grid.axes[lam];
    let (lo, hi) = (axis.from.min(axis.to), axis.from.max(axis.to));
    let others: Vec<&Axis> = grid.axes.iter().filter(|a| a.param != param).collect();
    let rows: usize = others.iter().map(|a| a.steps).product();
    let mut coords_all = Vec::with_capacity(rows);
    let mut models = Vec::with_capacity(rows);
    for mut r in 0..rows {
        let mut coords = vec![0.0; others.len()];
        for (k, a) in others.iter().enumerate().rev() {
            coords[k] = a.value(r % a.steps);
            r /= a.steps;
        }
        let mut model = grid.base.clone();
        for (a, &v) in others.iter().zip(&coords) {
            a.param.set(&mut model, v);
        }
        coords_all.push(coords);
        models.push(model);
    }
    let crossings = locate_along(&models, &grid.plan, param, (lo, hi), tol, integrator)
        .map_err(BoundaryError::Device)?;
    Ok((
        others,
        crossings.into_iter().zip(coords_all).map(|(c, coords)| Crossing { coords, ..c }).collect(),
    ))
}

/// Why [`locus`] gave no locus: the grid cannot have one, or the device failed.
#[derive(Debug)]
pub enum BoundaryError {
    Grid(GridError),
    Device(Error),
}

/// The CSV of `gyroscan boundary`: the other axes, then lambda_c, bracket_width,
/// multiplier_kind, lambda_c_linear_estimate.
pub fn table(others: &[&Axis], rows: &[Crossing]) -> Table {
    table_along(Param::Lambda, others, rows)
}

/// [`table`] of a locus along `param`: its critical value is `<param>_c`; the linear estimate
/// is λ's only.
pub fn table_along(param: Param, others: &[&Axis], rows: &[Crossing]) -> Table {
    let mut header: Vec<String> = others.iter().map(|a| a.param.key().to_string()).collect();
    header.extend([format!("{}_c", param.key()), "bracket_width".into(), "multiplier_kind".into()]);
    let lambda = param == Param::Lambda;
    if lambda {
        header.push("lambda_c_linear_estimate".into());
    }
    let rows = rows
        .iter()
        .map(|c| {
            let mut r: Vec<String> = c.coords.iter().map(|&v| cell(v)).collect();
            r.push(cell(c.lambda_c));
            r.push(cell(c.bracket_width));
            r.push(c.kind.map_or("none", |k| k.name()).to_string());
            if lambda {
                r.push(cell(c.linear_estimate));
            }
            r
        })
        .collect();
    Table { header, rows }
}
