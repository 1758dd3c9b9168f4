//! The CPU reference backend: every point integrated in f64, points spread over all cores in
//! groups of [`LANES`] rings per kernel call (see [`super::lanes`]). Results come back in grid
//! order, the same bytes whatever the number of threads.

use rayon::prelude::*;

use super::lanes::{integrate_lanes, LANES};
use crate::error::Error;
use crate::grid::Grid;
use crate::integration::{initial_state, integrate};
use crate::observables::Observables;

pub struct CpuBackend;

impl CpuBackend {
    pub fn describe(&self, threads: usize) -> String {
        format!("cpu (f64 reference integrator, {threads} threads)")
    }

    /// Observables of points `range` of `grid`, in grid order, on `threads` threads.
    pub fn run(
        &self,
        grid: &Grid,
        range: std::ops::Range<usize>,
        threads: usize,
    ) -> Result<Vec<Observables>, Error> {
        let pool = pool(threads)?;
        // Groups of up to LANES consecutive points of one ring size and topology.
        let mut starts: Vec<usize> = Vec::new();
        let mut last = None;
        for i in range.clone() {
            let m = grid.point(i).model;
            let key = Some((m.n, m.coupling));
            if key != last || starts.last().is_some_and(|&s| i - s == LANES) {
                starts.push(i);
                last = key;
            }
        }
        let ends: Vec<usize> = starts.iter().skip(1).copied().chain([range.end]).collect();
        let groups: Vec<Vec<Observables>> = pool.install(|| {
            starts
                .into_par_iter()
                .zip(ends)
                .map(|(start, end)| {
                    let models: Vec<_> = (start..end).map(|i| grid.point(i).model).collect();
                    let states: Vec<_> = models
                        .iter()
                        .map(|m| initial_state(m, &grid.integration, grid.initial.as_ref()))
                        .collect();
                    integrate_lanes(&models, &grid.integration, &states)
                })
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
