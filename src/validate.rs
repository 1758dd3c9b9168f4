//! GPU (f32 or f64) against the CPU reference (f64) on the same points: the largest deviation
//! of each observable and pass/fail against the tolerances of the GPU's precision, documented
//! in README.

use crate::backend::gpu::GpuBackend;
use crate::error::Error;
use crate::evaluate::{reference_point, single_runs};
use crate::grid::Grid;
use crate::observables::{wrap, Observables, Status};

/// Largest sample `validate` takes by default.
pub const DEFAULT_SAMPLE: usize = 4096;

/// `k` grid indices spread evenly over `0..len` (all of them when k ≥ len).
pub fn sample(len: usize, k: usize) -> Vec<usize> {
    if k >= len {
        return (0..len).collect();
    }
    (0..k).map(|i| i * len / k).collect()
}

/// Points `index` of `grid` (one run each, from the grid's start) on `gpu` and on the scalar
/// f64 reference (on `threads` threads), compared. Contiguous runs of the sample go to the GPU
/// as one batch each.
pub fn compare_backends(
    grid: &Grid,
    gpu: &GpuBackend,
    threads: usize,
    index: &[usize],
) -> Result<Report, Error> {
    use rayon::prelude::*;
    let mut gpu_rows = Vec::with_capacity(index.len());
    let mut i = 0;
    while i < index.len() {
        let mut j = i + 1;
        while j < index.len() && index[j] == index[j - 1] + 1 {
            j += 1;
        }
        gpu_rows.extend(single_runs(gpu, grid, index[i]..index[j - 1] + 1)?);
        i = j;
    }
    let cpu_rows: Vec<Observables> = crate::backend::cpu::pool(threads)?
        .install(|| index.par_iter().map(|&i| reference_point(grid, i)).collect());
    let mut report = Report::compare(&cpu_rows, &gpu_rows, index);
    if grid.plan.floquet {
        report.floquet =
            Some(multiplier_deviation(grid, gpu, threads, index, &cpu_rows, &gpu_rows)?);
    }
    Ok(report.within(Tolerances::of(gpu.precision())))
}

/// The largest distance between the leading Floquet multipliers the two backends give, each of
/// the orbit through its own final state, over the points bounded on both (a complex pair
/// compared by its real part and |imaginary part|, since which of the two leads is arbitrary).
fn multiplier_deviation(
    grid: &Grid,
    gpu: &GpuBackend,
    threads: usize,
    index: &[usize],
    cpu_rows: &[Observables],
    gpu_rows: &[Observables],
) -> Result<f64, Error> {
    use crate::backend::Integrator;
    let both: Vec<usize> = (0..index.len())
        .filter(|&k| cpu_rows[k].status == Status::Ok && gpu_rows[k].status == Status::Ok)
        .collect();
    let models: Vec<_> = both.iter().map(|&k| grid.point(index[k]).model).collect();
    let states = |rows: &[Observables]| -> Vec<Vec<f64>> {
        both.iter().map(|&k| rows[k].final_state.clone()).collect()
    };
    let (cs, gs) = (states(cpu_rows), states(gpu_rows));
    let (cr, gr): (Vec<&[f64]>, Vec<&[f64]>) =
        (cs.iter().map(|v| &v[..]).collect(), gs.iter().map(|v| &v[..]).collect());
    let cpu = crate::backend::cpu::CpuBackend::new(threads)?;
    let c = cpu.multipliers(&grid.plan, &models, &cr)?;
    let g = gpu.multipliers(&grid.plan, &models, &gr)?;
    Ok(c.iter().zip(&g).fold(0.0, |m: f64, (c, g)| {
        let (a, b) = (c.leading, g.leading);
        m.max((a.0 - b.0).hypot(a.1.abs() - b.1.abs()))
    }))
}

/// Amplitudes: |Δamp_j| / max_k amp_k (same axis, same point).
pub const AMP_TOL: f64 = 1e-4;
/// Phases (rad), compared where amp_j > [`PHASE_MIN_AMP`] · max_k amp_k.
pub const PHASE_TOL: f64 = 1e-3;
pub const PHASE_MIN_AMP: f64 = 1e-3;
/// Means: |Δ RMS_j(mean_j)| / max_k amp_x_k, the size of the buckling, at points that settled
/// (`settle` below this on both backends: a point whose own observables still change by more
/// between the halves of its window cannot be compared more finely). The per-gyroscope means
/// are reported too but not held to it: near the pitchfork the orientation of the buckling
/// pattern is nearly neutral and drifts over thousands of periods, and f32 round-off moves it
/// (see README, "GPU tolerances").
pub const MEAN_TOL: f64 = 1e-3;
/// A point is synchronized when sync_error is below this.
pub const SYNC_THRESHOLD: f64 = 1e-3;

/// What `validate` holds the GPU rows to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    pub amp: f64,
    pub phase: f64,
    pub mean: f64,
    /// Whether every point must have the CPU's class and pattern (the buckled pattern's
    /// orientation included) and each gyroscope's mean be within `mean`: in f64, where no
    /// round-off moves the nearly neutral orientation; not in f32 (README, "GPU tolerances").
    pub exact_classes: bool,
    /// |Δμ| of the leading Floquet multipliers, where held (f64).
    pub floquet: Option<f64>,
}

impl Tolerances {
    /// f32: [`AMP_TOL`], [`PHASE_TOL`], [`MEAN_TOL`]; f64: 1e-9 for each, the classes, and
    /// 1e-9 on the leading Floquet multiplier.
    pub fn of(precision: crate::backend::gpu::Precision) -> Tolerances {
        match precision {
            crate::backend::gpu::Precision::F32 => {
                let (amp, phase, mean) = (AMP_TOL, PHASE_TOL, MEAN_TOL);
                Tolerances { amp, phase, mean, exact_classes: false, floquet: None }
            }
            crate::backend::gpu::Precision::F64 => {
                let (amp, phase, mean) = (1e-9, 1e-9, 1e-9);
                Tolerances { amp, phase, mean, exact_classes: true, floquet: Some(1e-9) }
            }
        }
    }
}

/// Largest deviations over a set of points.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Report {
    pub points: usize,
    pub amp: f64,
    pub phase: f64,
    /// |Δ RMS of the means| / max amp.
    pub mean_rms: f64,
    /// max_j |Δmean_j| / max amp (informational).
    pub mean: f64,
    /// Points not held to the means tolerance because they had not settled.
    pub unsettled: usize,
    /// Points whose synchronized/not verdict differs.
    pub verdicts: Vec<usize>,
    /// Points diverged on one backend only.
    pub statuses: Vec<usize>,
    /// Points whose class or pattern differs.
    pub classes: Vec<usize>,
    /// Largest |Δμ| of the leading Floquet multipliers, where the grid computes them.
    pub floquet: Option<f64>,
    /// What it is held to.
    pub tolerances: Tolerances,
}

impl Default for Tolerances {
    fn default() -> Tolerances {
        Tolerances::of(crate::backend::gpu::Precision::F32)
    }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

fn max_of(v: &[f64]) -> f64 {
    v.iter().cloned().fold(0.0, f64::max)
}

impl Report {
    /// Compare `gpu` with the reference `cpu`, point by point (`index[i]` names point i).
    pub fn compare(cpu: &[Observables], gpu: &[Observables], index: &[usize]) -> Report {
        let mut r = Report { points: cpu.len(), ..Report::default() };
        for ((c, g), &i) in cpu.iter().zip(gpu).zip(index) {
            if c.status != g.status {
                r.statuses.push(i);
                continue;
            }
            if c.status == Status::Diverged {
                continue;
            }
            if (c.sync_error < SYNC_THRESHOLD) != (g.sync_error < SYNC_THRESHOLD) {
                r.verdicts.push(i);
            }
            use crate::classify::{classify, pattern};
            if classify(c) != classify(g) || pattern(c) != pattern(g) {
                r.classes.push(i);
            }
            let scale_x = max_of(&c.amp_x);
            for (ca, ga, cp, gp, scale) in [
                (&c.amp_x, &g.amp_x, &c.phase_x, &g.phase_x, scale_x),
                (&c.amp_y, &g.amp_y, &c.phase_y, &g.phase_y, max_of(&c.amp_y)),
            ] {
                if scale == 0.0 {
                    continue;
                }
                for j in 0..ca.len() {
                    r.amp = r.amp.max((ga[j] - ca[j]).abs() / scale);
                    if ca[j] > PHASE_MIN_AMP * scale {
                        r.phase = r.phase.max(wrap(gp[j] - cp[j]).abs());
                    }
                }
            }
            if scale_x > 0.0 {
                for j in 0..c.mean_x.len() {
                    r.mean = r.mean.max((g.mean_x[j] - c.mean_x[j]).abs() / scale_x);
                }
                if c.settle.max(g.settle) < MEAN_TOL {
                    let d = (rms(&g.mean_x) - rms(&c.mean_x)).abs() / scale_x;
                    r.mean_rms = r.mean_rms.max(d);
                } else {
                    r.unsettled += 1;
                }
            }
        }
        r
    }

    /// Held to `tolerances` instead of f32's.
    pub fn within(self, tolerances: Tolerances) -> Report {
        Report { tolerances, ..self }
    }

    pub fn passed(&self) -> bool {
        let t = &self.tolerances;
        self.amp <= t.amp
            && self.phase <= t.phase
            && self.mean_rms <= t.mean
            && (!t.exact_classes || (self.mean <= t.mean && self.classes.is_empty()))
            && self.verdicts.is_empty()
            && self.statuses.is_empty()
            && match (self.floquet, t.floquet) {
                (Some(d), Some(tol)) => d <= tol,
                _ => true,
            }
    }

    /// Lines for the terminal.
    pub fn render(&self) -> String {
        let t = &self.tolerances;
        let mark = |ok: bool| if ok { "ok" } else { "FAIL" };
        let per = match t.exact_classes {
            true => format!("(tolerance {:e})  {}", t.mean, mark(self.mean <= t.mean)),
            false => "(per gyroscope, not held to a tolerance)".to_string(),
        };
        let classes = match t.exact_classes {
            true => mark(self.classes.is_empty()),
            false => "(not held: f32 moves the nearly neutral orientation)",
        };
        let floquet = match (self.floquet, t.floquet) {
            (None, _) => "multiplier  not computed (the grid has floquet = false)\n".to_string(),
            (Some(d), Some(tol)) => {
                format!("multiplier max |Δμ|         {d:.3e}  (tolerance {tol:e})  {}\n", mark(d <= tol))
            }
            (Some(d), None) => format!(
                "multiplier max |Δμ|         {d:.3e}  (not held in f32: round-off splits degenerate pairs, README \"Floquet multipliers\")\n"
            ),
        };
        format!(
            "points compared: {}\n\
             amplitude  max |Δ|/max amp   {:.3e}  (tolerance {:e})  {}\n\
             phase      max |Δ| (rad)     {:.3e}  (tolerance {:e})  {}\n\
             means      max |Δ rms|/max amp {:.3e}  (tolerance {:e}; {} unsettled points not held to it)  {}\n\
             means      max |Δ|/max amp   {:.3e}  {per}\n\
             class or pattern differs at {} points {:?}  {classes}\n\
             sync verdict (sync_error < {SYNC_THRESHOLD:e}) differs at {} points {:?}  {}\n\
             diverged on one backend only at {} points {:?}  {}\n{floquet}",
            self.points,
            self.amp,
            t.amp,
            mark(self.amp <= t.amp),
            self.phase,
            t.phase,
            mark(self.phase <= t.phase),
            self.mean_rms,
            t.mean,
            self.unsettled,
            mark(self.mean_rms <= t.mean),
            self.mean,
            self.classes.len(),
            &self.classes[..self.classes.len().min(10)],
            self.verdicts.len(),
            &self.verdicts[..self.verdicts.len().min(10)],
            mark(self.verdicts.is_empty()),
            self.statuses.len(),
            &self.statuses[..self.statuses.len().min(10)],
            mark(self.statuses.is_empty()),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observables::diverged;

    fn obs(amp: f64, phase: f64, mean: f64, sync: f64) -> Observables {
        let mut o = diverged(2, 7);
        o.status = Status::Ok;
        o.amp_x = vec![amp, amp];
        o.amp_y = vec![amp, 0.0];
        o.phase_x = vec![phase, phase];
        o.phase_y = vec![phase, 3.0];
        o.mean_x = vec![mean, 0.0];
        o.sync_error = sync;
        o.settle = 0.0;
        o
    }

    #[test]
    fn deviations_are_measured_against_the_reference() {
        let cpu = [obs(1.0, 3.1, 0.0, 1e-9)];
        // Phase wraps around ±π; the y phase of a zero amplitude is not compared.
        let gpu = [obs(1.00005, 3.1005 - 2.0 * std::f64::consts::PI, 2e-4, 2e-6)];
        let r = Report::compare(&cpu, &gpu, &[7]);
        assert!((r.amp - 5e-5).abs() < 1e-12);
        assert!((r.phase - 5e-4).abs() < 1e-9, "{}", r.phase);
        assert!((r.mean - 2e-4).abs() < 1e-12);
        assert!((r.mean_rms - 2e-4 / 2f64.sqrt()).abs() < 1e-12);
        assert!(r.passed(), "{r:?}");
        let r = Report::compare(&cpu, &[obs(1.0, 3.1, 0.0, 0.5)], &[7]);
        assert_eq!(r.verdicts, vec![7]);
        assert!(!r.passed());
        let r = Report::compare(&cpu, &[diverged(2, 7)], &[3]);
        assert_eq!(r.statuses, vec![3]);
        // In f64 the leading multipliers are held to 1e-9; in f32 they are only shown.
        let f64 = Tolerances::of(crate::backend::gpu::Precision::F64);
        let mut r = Report::compare(&cpu, &cpu, &[7]).within(f64);
        r.floquet = Some(2e-9);
        assert!(!r.passed() && r.render().contains("2.000e-9  (tolerance 1e-9)  FAIL"));
        r.floquet = Some(1e-12);
        assert!(r.passed());
        let r = Report { floquet: Some(0.1), ..Report::compare(&cpu, &cpu, &[7]) };
        assert!(r.passed() && r.render().contains("not held in f32"));
    }
}
