//! The CPU reference backend: every point integrated in f64, points spread over all cores.
//! Results come back in grid order whatever the number of threads.

use rayon::prelude::*;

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
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::Backend(format!("cannot start {threads} CPU threads: {e}")))?;
        Ok(pool.install(|| range.into_par_iter().map(|i| run_point(grid, i)).collect()))
    }
}

/// Integrate point `i` of `grid` on the CPU in f64.
pub fn run_point(grid: &Grid, i: usize) -> Observables {
    let model = grid.point(i).model;
    let s0 = initial_state(&model, &grid.integration, grid.initial.as_ref());
    integrate::<f64>(&model, &grid.integration, &s0)
}
