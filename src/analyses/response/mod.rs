//! Frequency response of one gyroscope from the averaged equations (Appendix A of the paper).
//!
//! With the van der Pol variables u of x = u1 cos w_d t − u2 sin w_d t (and u3, u4 for y), the
//! averaged equations (A4), multiplied by 2w/ε (a positive factor), are F(u; w_d) = 0 with
//!
//! ```text
//! F1 = −a u1 + Δ u2 + g u3 − k r_x² u2        F3 = −g u1 − a u3 + Δ u4 − k r_y² u4
//! F2 = −Δ u1 − a u2 + g u4 + k r_x² u1 − A_d   F4 = −g u2 − Δ u3 − a u4 + k r_y² u3
//! ```
//!
//! in SI units: a = c w_d, Δ = m w_d² − κ, g = 2 m Ω_z w_d, k = 3μ/4 (derived anew here; it
//! agrees with (A4)). In complex form, z_x = u1 + i u2 and z_y = u3 + i u4 with
//! q(R) = −a − iΔ + i k R:  q(|z_x|²) z_x + g z_y = i A_d  and  q(|z_y|²) z_y = g z_x.
//! Eliminating z_x leaves one real polynomial of degree 9 in R_y = r_y² (degree 3 in r_x² when
//! Ω_z = 0), whose real roots ≥ 0 are every fixed point at that w_d ([`Averaged::fixed_points`]).
//! [`Averaged::branches`] follows them in w_d by pseudo-arclength continuation and locates the
//! saddle-nodes. The model drives with sin w_d t where the paper has cos: phases are those of
//! the paper's u (θ_x = atan2(u2, u1)), the amplitudes are the same.
//!
//! Everything is computed in scaled units: u = L U with L = A_d / (c w0), F / A_d, and the
//! continuation parameter p = (w_d − w0) m / c (the detuning in half-bandwidths).

mod averaged;
mod continuation;
mod polynomial;

pub use averaged::{Averaged, FixedPoint};
pub use continuation::Branch;

use crate::engine::backend::Integrator;
use crate::error::Error;
use crate::grid::{Grid, Param};
use crate::output::response_csv as rc;
use crate::output::{cell, Table};
use crate::physics::observables::Status;
use crate::physics::plan::Sweep;

/// Parameters a response grid may sweep besides `drive_frequency` (the single gyroscope's).
pub const SECOND_AXES: [Param; 6] =
    [Param::Mass, Param::Damping, Param::Stiffness, Param::Cubic, Param::AD, Param::OmegaZ];

/// Checks a grid for `gyroscan response`: `drive_frequency` is the last axis, at most one
/// other axis (of [`SECOND_AXES`]), one gyroscope without mass spread, noise or `[initial]`.
/// Returns the message for the key at fault.
pub fn check(grid: &Grid) -> Result<(), (String, String)> {
    let swept: Vec<_> =
        grid.axes.iter().filter(|a| a.steps > 1 || a.param == Param::DriveFrequency).collect();
    match grid.axes.last() {
        Some(a) if a.param == Param::DriveFrequency => {}
        _ => {
            return Err((
                "axes.drive_frequency".into(),
                "gyroscan response needs a drive_frequency axis, written last in [axes]".into(),
            ))
        }
    }
    if let Some(a) =
        swept.iter().find(|a| a.param != Param::DriveFrequency && !SECOND_AXES.contains(&a.param))
    {
        return Err((
            format!("axes.{}", a.param.key()),
            "plays no part in one gyroscope's response; a second axis may be mass, damping, \
             stiffness, cubic, A_d or Omega_z"
                .into(),
        ));
    }
    if swept.len() > 2 {
        return Err((
            "axes".into(),
            "gyroscan response takes drive_frequency and at most one other axis".into(),
        ));
    }
    let b = &grid.base;
    if b.masses.is_some() || b.mass_spread != 0.0 {
        return Err((
            "model.mass_spread".into(),
            "the response is one gyroscope's: remove `masses` and `mass_spread`".into(),
        ));
    }
    if b.noise_d != 0.0 {
        return Err((
            "model.noise_D".into(),
            "the averaged equations have no noise: remove noise_D".into(),
        ));
    }
    if grid.initial.is_some() {
        return Err((
            "initial".into(),
            "the sweeps start from the seeded start: remove [initial]".into(),
        ));
    }
    // The scaled equations divide by A_d and by c: every value the grid gives them must be
    // nonzero, the fixed ones and those of a second axis.
    for i in 0..grid.len() {
        let m = grid.point(i).model;
        for (key, bad) in [("A_d", m.a_d == 0.0), ("damping", m.damping <= 0.0)] {
            if bad {
                let section =
                    if swept.iter().any(|a| a.param.key() == key) { "axes" } else { "model" };
                return Err((
                    format!("{section}.{key}"),
                    "the averaged response needs A_d != 0 and damping > 0".into(),
                ));
            }
        }
    }
    Ok(())
}

/// The CSV of `gyroscan response`: the averaged branches (and their saddle-nodes) of every
/// value of the second axis, then with `sweeps` the simulated up- and down-sweeps of w_d
/// (gyroscope 1 of an uncoupled pair) on `backend`.
pub fn table(grid: &Grid, backend: Option<&dyn Integrator>) -> Result<Table, Error> {
    let second = grid.axes.iter().find(|a| a.param != Param::DriveFrequency && a.steps > 1);
    let w_axis = grid.axes.last().expect("checked: drive_frequency is the last axis");
    let w_values = w_axis.values();
    let (lo, hi) = (
        w_values.iter().cloned().fold(f64::MAX, f64::min),
        w_values.iter().cloned().fold(f64::MIN, f64::max),
    );
    let header = rc::header(second.map(|a| a.param.key()));
    let mut rows = Vec::new();
    let values = second.map_or(vec![f64::NAN], |a| a.values());
    for &v in &values {
        let mut model = grid.point(0).model;
        if let Some(a) = second {
            a.param.set(&mut model, v);
        }
        let avg = Averaged::new(&model);
        for (id, branch) in avg.branches(lo, hi, &w_values).iter().enumerate() {
            let kinds = branch
                .points
                .iter()
                .map(|p| (p, rc::POINT))
                .chain(branch.saddle_nodes.iter().map(|p| (p, rc::SADDLE_NODE)));
            for (p, kind) in kinds {
                if p.w_d < lo || p.w_d > hi {
                    continue;
                }
                let mut r = vec![rc::AVERAGED.to_string()];
                if second.is_some() {
                    r.push(cell(v));
                }
                r.extend([
                    cell(p.w_d),
                    id.to_string(),
                    kind.to_string(),
                    cell(p.r_x()),
                    cell(p.r_y()),
                    cell(p.theta_x()),
                    cell(p.theta_y()),
                    p.stable().to_string(),
                    "ok".to_string(),
                ]);
                rows.push(r);
            }
        }
    }
    if let Some(backend) = backend {
        for direction in [Sweep::Up, Sweep::Down] {
            let mut g = grid.clone();
            g.base.n = 2;
            g.base.lambda = 0.0;
            g.plan.sweep = direction;
            g.plan.floquet = false;
            let observed = crate::engine::evaluate::points(backend, &g, 0..g.len())?;
            for (i, o) in observed.iter().enumerate() {
                let point = g.point(i);
                let source = if direction == Sweep::Up { rc::SWEEP_UP } else { rc::SWEEP_DOWN };
                let mut r = vec![source.to_string()];
                if let Some(a) = second {
                    r.push(cell(a.param.get(&point.model)));
                }
                let ok = o.status == Status::Ok;
                r.extend([
                    cell(point.model.drive_frequency),
                    String::new(),
                    rc::POINT.to_string(),
                    cell(o.amp_x[0]),
                    cell(o.amp_y[0]),
                    cell(o.phase_x[0]),
                    cell(o.phase_y[0]),
                    String::new(),
                    if ok { "ok" } else { "diverged" }.to_string(),
                ]);
                rows.push(r);
            }
        }
    }
    Ok(Table { header, rows })
}
