//! The CPU reference backend: every point integrated in f64, points spread over all cores in
//! groups of [`LANES`] rings per kernel call (see [`super::lanes`]). Results come back in grid
//! order, the same bytes whatever the number of threads.

use rayon::prelude::*;

use super::lanes::{integrate_lanes, LANES};
use crate::error::Error;
use crate::grid::Grid;
use crate::integration::{initial_state, integrate, Integration};
use crate::model::Physical;
use crate::observables::Observables;

pub struct CpuBackend;

impl CpuBackend {
    pub fn describe(&self, threads: usize) -> String {
        format!("cpu (f64 reference integrator, {threads} threads)")
    }

    /// Observables of points `range` of `grid` (one run each, from the grid's start), in grid
    /// order, on `threads` threads.
    pub fn run(
        &self,
        grid: &Grid,
        range: std::ops::Range<usize>,
        threads: usize,
    ) -> Result<Vec<Observables>, Error> {
        let models: Vec<_> = range.map(|i| grid.point(i).model).collect();
        let states: Vec<_> = models
            .iter()
            .map(|m| initial_state(m, &grid.integration, grid.initial.as_ref()))
            .collect();
        self.run_rings(&grid.integration, &models, &states, threads)
    }

    /// Integrate `models` from `states`, in order: groups of up to [`LANES`] consecutive rings
    /// of one ring size and topology per kernel call, the groups spread over `threads` threads.
    pub fn run_rings(
        &self,
        plan: &Integration,
        models: &[Physical],
        states: &[Vec<f64>],
        threads: usize,
    ) -> Result<Vec<Observables>, Error> {
        let pool = pool(threads)?;
        let mut starts: Vec<usize> = Vec::new();
        for (i, m) in models.iter().enumerate() {
            let same = i > 0 && (m.n, m.coupling) == (models[i - 1].n, models[i - 1].coupling);
            if !same || starts.last().is_some_and(|&s| i - s == LANES) {
                starts.push(i);
            }
        }
        let ends: Vec<usize> = starts.iter().skip(1).copied().chain([models.len()]).collect();
        let groups: Vec<Vec<Observables>> = pool.install(|| {
            starts
                .into_par_iter()
                .zip(ends)
                .map(|(a, b)| integrate_lanes(&models[a..b], plan, &states[a..b]))
                .collect()
        });
        Ok(groups.into_iter().flatten().collect())
    }
}

/// A pool of `threads` worker threads for one command.
pub fn pool(threads: usize) -> Result<rayon::ThreadPool, Error> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Backend(format!("cannot start {threads} CPU threads: {e}")))
}

/// Integrate point `i` of `grid` on the CPU in f64 with the scalar reference integrator (the
/// same numbers as [`CpuBackend::run`], one ring at a time).
pub fn run_point(grid: &Grid, i: usize) -> Observables {
    let model = grid.point(i).model;
    let s0 = initial_state(&model, &grid.integration, grid.initial.as_ref());
    integrate::<f64>(&model, &grid.integration, &s0)
}
