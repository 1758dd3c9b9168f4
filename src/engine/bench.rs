//! The fixed workload of `gyroscan bench` and the criterion benchmarks: rings with λ across
//! the critical coupling, timed through the same pipeline a scan uses ([`crate::engine::evaluate`]).

use std::time::Instant;

use crate::engine::backend::Integrator;
use crate::error::Error;
use crate::grid::Grid;
use crate::physics::plan::ring_steps;

/// The workload: `rings` couplings across the critical one for rings of `n`, `periods` drive
/// periods of 64 steps (half transient, half measured), no Floquet pass.
pub fn bench_grid(n: usize, rings: u64, periods: u64) -> Grid {
    Grid::from_toml(&format!(
        "[model]\nn = {n}\n[axes]\nlambda = {{ from = -0.90, to = -0.86, steps = {rings} }}\n\
         [integration]\ntransient_periods = {}\nmeasure_periods = {}\nfloquet = false\n",
        periods - periods / 2,
        periods / 2
    ))
    .expect("the bench grid is valid")
}

/// One timed run of the workload.
pub struct Timing {
    pub ring_steps: f64,
    pub seconds: f64,
    /// Of `seconds`, those the device spent in compute passes, where it measures them.
    pub kernel_seconds: Option<f64>,
}

impl Timing {
    pub fn rate(&self) -> f64 {
        self.ring_steps / self.seconds
    }
}

/// Time the whole of `grid` on `integrator`, after one warm-up on its first 64 points (shader
/// compilation, thread start).
pub fn time(integrator: &dyn Integrator, grid: &Grid) -> Result<Timing, Error> {
    crate::engine::evaluate::points(integrator, grid, 0..grid.len().min(64))?;
    let before = integrator.kernel_seconds();
    let start = Instant::now();
    crate::engine::evaluate::points(integrator, grid, 0..grid.len())?;
    let seconds = start.elapsed().as_secs_f64();
    let kernel_seconds = integrator.kernel_seconds().zip(before).map(|(a, b)| a - b);
    Ok(Timing { ring_steps: ring_steps(&grid.plan, grid.len()), seconds, kernel_seconds })
}

/// A short measured rate (ring-steps/s) of `integrator` for rings of `n`, with the noise of
/// [`NOISE`] or without: the workload with 20 periods and 65536 / n rings (64 to 1024, so
/// that large rings take no longer than small ones), after its warm-up (which compiles a
/// GPU's shader).
pub fn calibrate(integrator: &dyn Integrator, n: usize, noisy: bool) -> Result<f64, Error> {
    let rings = (65_536 / n.max(1)).clamp(64, 1024) as u64;
    let mut grid = bench_grid(n, rings, 20);
    if noisy {
        grid = Grid::from_toml(&format!(
            "[model]\nn = {n}\n{NOISE}\n[axes]\nlambda = {{ from = -0.90, to = -0.86, steps = {rings} }}\n\
             [integration]\ntransient_periods = 10\nmeasure_periods = 10\nfloquet = false\n"
        ))
        .expect("the noisy bench grid is valid");
    }
    Ok(time(integrator, &grid)?.rate())
}

/// The noise of the noisy calibration workload (model keys).
pub const NOISE: &str = "noise_D = 1e-13\ntau_c = 2e-4";
