//! One trajectory, to look at the waveform: point K of a grid integrated by the CPU reference
//! from the same seeded start as its scan row (realization 0, start 0), its drive and sense
//! displacements recorded at every sample of the last `periods` drive periods of the
//! measurement window, and the amplitude spectrum of the summed sense output over them.

use crate::engine::evaluate::runs_of;
use crate::grid::Grid;
use crate::output::{cell, Table};
use crate::physics::integrate::integrate_observed;
use crate::physics::observables::Observables;
use crate::physics::plan::step;

/// The recorded trajectory of one point.
pub struct Trace {
    pub n: usize,
    /// Time of each sample (s), from the start of the run.
    pub time: Vec<f64>,
    /// x_j and y_j (m) of each sample: `x[sample][j]`.
    pub x: Vec<Vec<f64>>,
    pub y: Vec<Vec<f64>>,
    /// The drive frequency (rad/s) and the periods recorded.
    pub drive_frequency: f64,
    pub periods: u64,
    /// The point's observables, as its scan row has them (before any Floquet pass).
    pub row: Observables,
}

/// Point `point` of `grid`, the last `periods` measured periods recorded.
pub fn trace(grid: &Grid, point: usize, periods: u64) -> Result<Trace, String> {
    let plan = &grid.plan;
    if point >= grid.len() {
        return Err(format!("point {point}: the grid has points 0 to {}", grid.len() - 1));
    }
    if periods == 0 || periods > plan.measure_periods {
        return Err(format!(
            "{periods} periods: record 1 to measure_periods = {} of them",
            plan.measure_periods
        ));
    }
    let (model, state) = runs_of(grid, point).swap_remove(0);
    let scales = model.scales();
    let h = step(&model.ring::<f64>(), plan);
    let p = plan.steps_per_period as u64;
    let first = plan.measure_periods - periods;
    let (mut time, mut xs, mut ys) = (Vec::new(), Vec::new(), Vec::new());
    // Steps since the start of the measurement; the transient's length (its own with
    // `transient = "auto"`) is added once it is known.
    let row = integrate_observed::<f64>(&model, plan, &state, |period, k, x, y| {
        if period >= first {
            time.push((period * p + k) as f64);
            xs.push(x.iter().map(|v| v * scales.length).collect());
            ys.push(y.iter().map(|v| v * scales.length).collect());
        }
    });
    let offset = (row.transient_periods * p) as f64;
    for t in &mut time {
        *t = (*t + offset) * h / scales.w0;
    }
    Ok(Trace {
        n: model.n,
        time,
        x: xs,
        y: ys,
        drive_frequency: model.drive_frequency,
        periods,
        row,
    })
}

impl Trace {
    /// t (s), x_1 … x_N, y_1 … y_N (m), one row per sample.
    pub fn table(&self) -> Table {
        let mut header = vec!["t".to_string()];
        header.extend((1..=self.n).map(|j| format!("x_{j}")));
        header.extend((1..=self.n).map(|j| format!("y_{j}")));
        let rows = (0..self.time.len())
            .map(|i| {
                std::iter::once(self.time[i])
                    .chain(self.x[i].iter().copied())
                    .chain(self.y[i].iter().copied())
                    .map(cell)
                    .collect()
            })
            .collect();
        Table { header, rows }
    }

    /// The amplitude spectrum of Σ_j y_j over the recorded periods: at frequency
    /// m · w_d / periods (rad/s), m = 0 … samples / 2, the amplitude (m) of that harmonic of
    /// the discrete Fourier transform (the mean for m = 0).
    pub fn spectrum(&self) -> Table {
        let s: Vec<f64> = self.y.iter().map(|y| y.iter().sum()).collect();
        let count = s.len();
        let rows = (0..=count / 2)
            .map(|m| {
                let (mut re, mut im) = (0.0, 0.0);
                for (k, v) in s.iter().enumerate() {
                    let th = 2.0 * std::f64::consts::PI * (m * k % count) as f64 / count as f64;
                    re += v * th.cos();
                    im -= v * th.sin();
                }
                let scale = if m == 0 { 1.0 } else { 2.0 } / count as f64;
                let w = m as f64 * self.drive_frequency / self.periods as f64;
                vec![cell(w), cell(scale * re.hypot(im))]
            })
            .collect();
        Table { header: vec!["frequency".into(), "amplitude".into()], rows }
    }
}
