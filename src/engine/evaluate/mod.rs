//! The point pipeline: every command that computes grid points (scan, boundary's neighbours,
//! response sweeps, validate, bench) calls [`points`]. Chunks of points are expanded into their
//! runs ([`runs_of`]: realizations, seeded starts, the uncoupled reference), integrated on an
//! [`Integrator`] in one batch, summarized into one row per point ([`summarize`]), then given
//! the Floquet multipliers of their final orbits; a grid with a sweep goes through
//! [`sweep`] instead, one step of the continuation per batch.

pub mod sweep;

use std::ops::Range;

use crate::engine::backend::Integrator;
use crate::error::Error;
use crate::grid::Grid;
use crate::physics::classify::{class_counts, classify, Class};
use crate::physics::floquet::Floquet;
use crate::physics::integrate::integrate;
use crate::physics::model::Physical;
use crate::physics::observables::{self, Observables, Status};
use crate::physics::observables::{SettledBy, Shooting};
use crate::physics::plan::Transient;
use crate::physics::plan::{
    initial_state, point_ring_steps, runs_per_point, seeded_state, Plan, Sweep,
};

/// Rings per backend call of [`points`] (runs of all points of one chunk of the grid).
const CHUNK_RINGS: usize = 1 << 18;

/// Observables of points `range` of `grid`, in grid order, with the Floquet multipliers of
/// their final orbits unless the grid turns them off.
///
/// Every run of a point goes to `integrator` in one batch with the runs of the other points
/// ([`runs_of`]): its realizations (realization r uses [`Plan::realization_seed`]) with
/// statistics in the row ([`observables::ensemble`]), its seeded starts (the row is start 0's,
/// with the class counts of all), and with `compare_uncoupled` every realization once more at
/// λ = 0.
pub fn points(
    integrator: &dyn Integrator,
    grid: &Grid,
    range: Range<usize>,
) -> Result<Vec<Observables>, Error> {
    if grid.plan.sweep != Sweep::None {
        return sweep::points(integrator, grid, range);
    }
    let models: Vec<Physical> = range.map(|i| grid.point(i).model).collect();
    points_of(integrator, grid, &models)
}

/// [`points`] of any parameter points of `grid` (no sweep), given as their models: what a
/// refining map computes at the points each level adds.
pub fn points_of(
    integrator: &dyn Integrator,
    grid: &Grid,
    points: &[Physical],
) -> Result<Vec<Observables>, Error> {
    let plan = &grid.plan;
    let runs = runs_per_point(plan) as usize;
    let per_chunk = (CHUNK_RINGS / runs).max(1);
    let mut rows = Vec::with_capacity(points.len());
    for chunk_points in points.chunks(per_chunk) {
        let (mut models, mut states) = (Vec::new(), Vec::new());
        for point in chunk_points {
            for (m, s) in runs_of_model(grid, point) {
                models.push(m);
                states.push(s);
            }
        }
        let out = run_rings(integrator, plan, &models, &states)?;
        let mut chunk: Vec<Observables> = out.chunks(runs).map(|r| summarize(plan, r)).collect();
        if plan.floquet {
            add_floquet_of(integrator, plan, chunk_points, &mut chunk)?;
        }
        rows.extend(chunk);
    }
    Ok(rows)
}

/// How `integrator` computes the rows of `grid`, for stderr.
pub fn describe(integrator: &dyn Integrator, grid: &Grid) -> String {
    match grid.plan.sweep {
        Sweep::None => integrator.describe(),
        s => format!("{}, sweep {} along the last axis", integrator.describe(), s.name()),
    }
}

/// Every run of point `i`, as (model, dimensionless start): realizations r = 0..R (model and
/// seeded with [`Plan::realization_seed`]) each with its starts s = 0..K (seeded with
/// [`Plan::start_seed`]), then with `compare_uncoupled` realization r again at λ = 0.
pub fn runs_of(grid: &Grid, i: usize) -> Vec<(Physical, Vec<f64>)> {
    runs_of_model(grid, &grid.point(i).model)
}

/// [`runs_of`] the point whose model is `point`.
pub fn runs_of_model(grid: &Grid, point: &Physical) -> Vec<(Physical, Vec<f64>)> {
    let plan = &grid.plan;
    let explicit = grid.initial.as_ref();
    let mut out = Vec::new();
    let seeded = |r: u32| Physical { mass_seed: plan.realization_seed(r), ..point.clone() };
    for r in 0..plan.realizations.max(1) {
        let m = seeded(r);
        for s in 0..plan.initial_conditions.max(1) {
            out.push((m.clone(), seeded_state(&m, plan, plan.start_seed(r, s), explicit)));
        }
    }
    if plan.compare_uncoupled {
        for r in 0..plan.realizations.max(1) {
            let m = Physical { lambda: 0.0, ..seeded(r) };
            let state = seeded_state(&m, plan, plan.start_seed(r, 0), explicit);
            out.push((m, state));
        }
    }
    out
}

/// The row of one point from its runs, in the order of [`runs_of`].
pub fn summarize(plan: &Plan, runs: &[Observables]) -> Observables {
    let count = (plan.realizations.max(1) * plan.initial_conditions.max(1)) as usize;
    let (main, reference) = runs.split_at(count);
    let mut row = if plan.realizations > 1 { observables::ensemble(main) } else { main[0].clone() };
    if plan.realizations > 1 || plan.initial_conditions > 1 {
        row.class_counts = class_counts(main);
    }
    // The longest transient of the point's runs, and whether every run that stayed bounded
    // settled (none did if none stayed bounded).
    let bounded: Vec<&Observables> = main.iter().filter(|o| o.status == Status::Ok).collect();
    row.transient_periods = bounded.iter().map(|o| o.transient_periods).max().unwrap_or(0);
    row.settled = !bounded.is_empty() && bounded.iter().all(|o| o.settled);
    row.shooting = shooting_of(main, runs);
    if plan.compare_uncoupled {
        let ok: Vec<&Observables> = reference.iter().filter(|o| o.status == Status::Ok).collect();
        let phases: Vec<f64> = ok.iter().flat_map(|o| o.window_phases.iter().copied()).collect();
        row.phase_drift_uncoupled = Some(observables::phase_spread(&phases));
        row.phase_jitter_uncoupled = Some(observables::pooled_jitter(&ok));
    }
    row
}

/// The runs of `models` from `states` under `plan`: the backend's, or under `transient =
/// "shoot"` the shoot's ([`crate::engine::orbit::shoot::run_rings`]) on the backend.
pub fn run_rings(
    integrator: &dyn Integrator,
    plan: &Plan,
    models: &[Physical],
    states: &[Vec<f64>],
) -> Result<Vec<Observables>, Error> {
    match plan.transient {
        Transient::Shoot => {
            crate::engine::orbit::shoot::run_rings(integrator, plan, models, states)
        }
        _ => integrator.run_rings(plan, models, states),
    }
}

/// How the runs of one point settled under `transient = "shoot"` (`None` under the others):
/// by Newton if every run of `main` (the realizations and starts) did, the most Newton
/// iterations and the largest residual of them, and the ring-steps of all `runs`.
fn shooting_of(main: &[Observables], runs: &[Observables]) -> Option<Shooting> {
    let each: Vec<Shooting> = main.iter().filter_map(|o| o.shooting).collect();
    let first = *each.first()?;
    let shot = each.iter().all(|s| s.by == SettledBy::Shoot);
    Some(Shooting {
        by: if shot { SettledBy::Shoot } else { SettledBy::Integrate },
        newton_iterations: each.iter().map(|s| s.newton_iterations).max().unwrap_or(0),
        residual: each.iter().map(|s| s.residual).fold(first.residual, f64::max),
        ring_steps: runs.iter().filter_map(|o| o.shooting).map(|s| s.ring_steps).sum(),
    })
}

/// The ring-steps a row of `plan` took, over all its runs: counted by the shoot
/// ([`Shooting::ring_steps`]), else from its transient ([`point_ring_steps`]).
pub fn ring_steps_of(plan: &Plan, row: &Observables) -> f64 {
    match row.shooting {
        Some(s) => s.ring_steps,
        None => point_ring_steps(plan, row.transient_periods),
    }
}

/// Fill in the Floquet multipliers of rows `start..` of `grid` from their final states: every
/// bounded, noiseless row that is not `unlocked` (a noisy orbit has no monodromy, and an
/// unlocked point's final state is no periodic orbit: their Floquet columns stay empty) and
/// has none yet (a shoot's orbit has those of its last monodromy).
pub fn add_floquet(
    integrator: &dyn Integrator,
    grid: &Grid,
    start: usize,
    rows: &mut [Observables],
) -> Result<(), Error> {
    let models: Vec<Physical> = (start..start + rows.len()).map(|i| grid.point(i).model).collect();
    add_floquet_of(integrator, &grid.plan, &models, rows)
}

/// [`add_floquet`] of rows whose models are `models`.
pub fn add_floquet_of(
    integrator: &dyn Integrator,
    plan: &Plan,
    models: &[Physical],
    rows: &mut [Observables],
) -> Result<(), Error> {
    let due: Vec<usize> = (0..rows.len())
        .filter(|&k| {
            rows[k].status == Status::Ok
                && rows[k].floquet.is_none()
                && models[k].noise_d == 0.0
                && classify(&rows[k]) != Class::Unlocked
        })
        .collect();
    let ms: Vec<Physical> = due.iter().map(|&k| models[k].clone()).collect();
    let states: Vec<&[f64]> = due.iter().map(|&k| &rows[k].final_state[..]).collect();
    let found = integrator.multipliers(plan, &ms, &states)?;
    for (k, f) in due.into_iter().zip(found) {
        rows[k].floquet = Some(f).filter(Floquet::is_known);
    }
    Ok(())
}

/// Each of `points` of `grid` with its start from the grid's seed (or its explicit
/// `[initial]` state): one run per point, what `validate` compares.
pub fn first_runs(
    grid: &Grid,
    points: impl IntoIterator<Item = usize>,
) -> (Vec<Physical>, Vec<Vec<f64>>) {
    let models: Vec<Physical> = points.into_iter().map(|i| grid.point(i).model).collect();
    let states =
        models.iter().map(|m| initial_state(m, &grid.plan, grid.initial.as_ref())).collect();
    (models, states)
}

/// Point `i` of `grid` integrated in f64 by the scalar reference loop, one run from the grid's
/// start, no Floquet pass: the number the lane kernel and the GPU are compared with.
pub fn reference_point(grid: &Grid, i: usize) -> Observables {
    let (models, states) = first_runs(grid, i..i + 1);
    integrate::<f64>(&models[0], &grid.plan, &states[0])
}

/// [`first_runs`] of `range` integrated on `integrator`: one row per point, no summaries and
/// no Floquet pass.
pub fn single_runs(
    integrator: &dyn Integrator,
    grid: &Grid,
    range: Range<usize>,
) -> Result<Vec<Observables>, Error> {
    let (models, states) = first_runs(grid, range);
    integrator.run_rings(&grid.plan, &models, &states)
}
