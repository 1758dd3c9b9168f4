//! GPU (f32 or f64) against the CPU reference (f64) on the same points: the largest deviation
//! of each observable and pass/fail against the tolerances of the GPU's precision, documented
//! in docs/gpu.md ("GPU tolerances").

use crate::engine::backend::gpu::GpuBackend;
use crate::engine::evaluate::{first_runs, reference_point, run_rings, single_runs};
use crate::error::Error;
use crate::grid::Grid;
use crate::physics::model::{Coupling, Physical};
use crate::physics::observables::{wrap, Observables, SettledBy, Status};
use crate::physics::plan::Transient;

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
/// as one batch each. Under `transient = "shoot"` each backend runs what its scan would (the
/// shoot, [`crate::engine::evaluate::run_rings`]; the CPU backend's shoot is the reference), and the
/// rows are compared as orbits ([`Report::compare_orbits`]).
pub fn compare_backends(
    grid: &Grid,
    gpu: &GpuBackend,
    threads: usize,
    index: &[usize],
) -> Result<Report, Error> {
    use rayon::prelude::*;
    let shoot = grid.plan.transient == Transient::Shoot;
    let (gpu_rows, cpu_rows) = if shoot {
        let cpu = crate::engine::backend::cpu::CpuBackend::new(threads)?;
        let (models, states) = first_runs(grid, index.iter().copied());
        (
            run_rings(gpu, &grid.plan, &models, &states)?,
            run_rings(&cpu, &grid.plan, &models, &states)?,
        )
    } else {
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
        let cpu_rows: Vec<Observables> = crate::engine::backend::cpu::pool(threads)?
            .install(|| index.par_iter().map(|&i| reference_point(grid, i)).collect());
        (gpu_rows, cpu_rows)
    };
    let mut report = match shoot {
        true => {
            let symmetries: Vec<Vec<Vec<usize>>> =
                index.iter().map(|&i| ring_symmetries(&grid.point(i).model)).collect();
            Report::compare_orbits(&cpu_rows, &gpu_rows, index, &symmetries)
        }
        false => Report::compare(&cpu_rows, &gpu_rows, index),
    };
    if grid.plan.floquet {
        report.floquet =
            Some(multiplier_deviation(grid, gpu, threads, index, &cpu_rows, &gpu_rows)?);
    }
    Ok(report.within(Tolerances::of(gpu.precision())))
}

/// The permutations of the gyroscopes (gyroscope j goes to `g[j]`) that map the ring of `model`
/// onto itself: every rotation, and for a bidirectional ring every reflection, where all
/// gyroscopes have the same parameters and no noise; the identity alone otherwise. Each maps
/// a periodic orbit onto another one (a buckled pattern onto its other orientations).
pub fn ring_symmetries(model: &Physical) -> Vec<Vec<usize>> {
    let r = model.ring::<f64>();
    let n = r.n;
    // All gyroscopes alike: the rotation by one maps the coefficients onto themselves.
    let uniform = r.alike_under(&(0..n).map(|j| (j + 1) % n).collect::<Vec<_>>());
    let mut g = vec![(0..n).collect::<Vec<usize>>()];
    if !uniform || !r.noise_gain.is_empty() {
        return g;
    }
    g.extend((1..n).map(|k| (0..n).map(|j| (j + k) % n).collect()));
    if r.coupling == Coupling::Bidirectional {
        g.extend((0..n).map(|k| (0..n).map(|j| (k + n - j) % n).collect()));
    }
    g
}

/// `o` with its gyroscopes permuted by `g` (gyroscope j's values go to `g[j]`), its means
/// negated where `flip`.
fn permuted(o: &Observables, g: &[usize], flip: bool) -> Observables {
    let mut p = o.clone();
    let perm = |v: &[f64]| {
        let mut out = v.to_vec();
        g.iter().enumerate().for_each(|(j, &k)| out[k] = v[j]);
        out
    };
    for (dst, src) in [
        (&mut p.amp_x, &o.amp_x),
        (&mut p.amp_y, &o.amp_y),
        (&mut p.phase_x, &o.phase_x),
        (&mut p.phase_y, &o.phase_y),
        (&mut p.mean_x, &o.mean_x),
    ] {
        *dst = perm(src);
    }
    if flip {
        p.mean_x.iter_mut().for_each(|m| *m = -*m);
    }
    p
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
    use crate::engine::backend::Integrator;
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
    let cpu = crate::engine::backend::cpu::CpuBackend::new(threads)?;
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
/// (see docs/gpu.md, "GPU tolerances").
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
    /// round-off moves the nearly neutral orientation; not in f32 (docs/gpu.md, "GPU tolerances").
    pub exact_classes: bool,
    /// |Δμ| of the leading Floquet multipliers, where held (f64).
    pub floquet: Option<f64>,
}

impl Tolerances {
    /// f32: [`AMP_TOL`], [`PHASE_TOL`], [`MEAN_TOL`]; f64: 1e-9 for each, the classes, and
    /// 1e-9 on the leading Floquet multiplier.
    pub fn of(precision: crate::engine::backend::gpu::Precision) -> Tolerances {
        match precision {
            crate::engine::backend::gpu::Precision::F32 => {
                let (amp, phase, mean) = (AMP_TOL, PHASE_TOL, MEAN_TOL);
                Tolerances { amp, phase, mean, exact_classes: false, floquet: None }
            }
            crate::engine::backend::gpu::Precision::F64 => {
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
    /// Under `transient = "shoot"`: points that one backend or both did not settle by Newton
    /// (integrated instead, each from where its own Newton left it): not held to the
    /// amplitude, phase and means tolerances. None for plain runs.
    pub off_orbit: Option<Vec<usize>>,
    /// Largest |Δμ| of the leading Floquet multipliers, where the grid computes them.
    pub floquet: Option<f64>,
    /// What it is held to.
    pub tolerances: Tolerances,
}

impl Default for Tolerances {
    fn default() -> Tolerances {
        Tolerances::of(crate::engine::backend::gpu::Precision::F32)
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
            r.add(c, g, i, true);
        }
        r
    }

    /// Compare rows of a shoot (`transient = "shoot"`) as orbits: each GPU row is taken as the
    /// image, under the ring's symmetries, nearest the CPU's row: a permutation of the
    /// gyroscopes among `symmetries[i]` ([`ring_symmetries`]), and x → −x a half period later
    /// (the model is odd in x and the drive flips sign over T/2: the means change sign, the
    /// amplitudes and phases stay). Next to λ_c the two backends' Newton iterations may end on
    /// different images of one buckled orbit, each an orbit of the ring. Only points that both
    /// backends settled by Newton are held to the amplitude, phase and means tolerances; the
    /// others are listed ([`Report::off_orbit`]) and still held to their verdicts and statuses.
    pub fn compare_orbits(
        cpu: &[Observables],
        gpu: &[Observables],
        index: &[usize],
        symmetries: &[Vec<Vec<usize>>],
    ) -> Report {
        let mut r = Report { points: cpu.len(), off_orbit: Some(Vec::new()), ..Report::default() };
        for (((c, g), &i), sym) in cpu.iter().zip(gpu).zip(index).zip(symmetries) {
            let d = |a: &[f64], b: &[f64]| {
                a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            };
            let distance = |o: &Observables| d(&c.amp_x, &o.amp_x).max(d(&c.mean_x, &o.mean_x));
            let g = sym
                .iter()
                .flat_map(|p| [permuted(g, p, false), permuted(g, p, true)])
                .min_by(|a, b| distance(a).total_cmp(&distance(b)))
                .unwrap_or_else(|| g.clone());
            let on_orbit = |o: &Observables| o.shooting.is_some_and(|s| s.by == SettledBy::Shoot);
            let held = on_orbit(c) && on_orbit(&g);
            if !held {
                r.off_orbit.get_or_insert_with(Vec::new).push(i);
            }
            r.add(c, &g, i, held);
        }
        r
    }

    /// Point `i`: `c` on the CPU, `g` on the GPU; its deviations held (amplitudes, phases,
    /// means) where `held`.
    fn add(&mut self, c: &Observables, g: &Observables, i: usize, held: bool) {
        let r = self;
        if c.status != g.status {
            r.statuses.push(i);
            return;
        }
        if c.status == Status::Diverged {
            return;
        }
        if (c.sync_error < SYNC_THRESHOLD) != (g.sync_error < SYNC_THRESHOLD) {
            r.verdicts.push(i);
        }
        use crate::physics::classify::{classify, pattern};
        if classify(c) != classify(g) || pattern(c) != pattern(g) {
            r.classes.push(i);
        }
        if !held {
            return;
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
                "multiplier max |Δμ|         {d:.3e}  (not held in f32: round-off splits degenerate pairs, docs/output.md)\n"
            ),
        };
        let orbits = match &self.off_orbit {
            None => String::new(),
            Some(v) => format!(
                "shoot: not settled by Newton on one backend or both at {} points {:?}  (not held to amplitude, phase, means: each integrated from where its Newton left it)\n",
                v.len(),
                &v[..v.len().min(10)]
            ),
        };
        format!(
            "points compared: {}\n{orbits}\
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
    use crate::physics::observables::diverged;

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
        let f64 = Tolerances::of(crate::engine::backend::gpu::Precision::F64);
        let mut r = Report::compare(&cpu, &cpu, &[7]).within(f64);
        r.floquet = Some(2e-9);
        assert!(!r.passed() && r.render().contains("2.000e-9  (tolerance 1e-9)  FAIL"));
        r.floquet = Some(1e-12);
        assert!(r.passed());
        let r = Report { floquet: Some(0.1), ..Report::compare(&cpu, &cpu, &[7]) };
        assert!(r.passed() && r.render().contains("not held in f32"));
    }

    /// A buckled (a, a, b) orbit on the CPU; the GPU's on another image of it (gyroscopes 1
    /// and 3 swapped and x → −x), which compare_orbits takes back and plain compare does not.
    #[test]
    fn shoot_rows_are_compared_up_to_the_ring_symmetries() {
        use crate::physics::observables::Shooting;
        let shot =
            |by| Some(Shooting { by, newton_iterations: 5, residual: 1e-12, ring_steps: 1.0 });
        let mut c = diverged(3, 7);
        c.status = Status::Ok;
        (c.amp_x, c.phase_x, c.mean_x) =
            (vec![1.0, 1.0, 0.8], vec![0.1, 0.1, 0.3], vec![0.2, 0.2, -0.4]);
        (c.amp_y, c.phase_y) = (vec![0.01, 0.01, 0.02], vec![1.0, 1.0, 1.2]);
        (c.sync_error, c.settle, c.shooting) = (0.5, 0.0, shot(SettledBy::Shoot));
        let mut g = c.clone();
        for v in [&mut g.amp_x, &mut g.phase_x, &mut g.mean_x, &mut g.amp_y, &mut g.phase_y] {
            v.swap(0, 2);
        }
        g.mean_x.iter_mut().for_each(|m| *m = -*m);
        g.amp_x[1] += 3e-5;
        let n3 = crate::physics::model::Physical::default();
        let sym = ring_symmetries(&n3);
        assert_eq!(sym.len(), 6, "{sym:?}");
        let r =
            Report::compare_orbits(&[c.clone()], &[g.clone()], &[4], std::slice::from_ref(&sym));
        assert!((r.amp - 3e-5).abs() < 1e-12 && r.mean < 1e-12, "{r:?}");
        assert!(r.passed() && r.off_orbit == Some(vec![]), "{r:?}");
        assert!(!Report::compare(&[c.clone()], &[g.clone()], &[4]).passed());
        // Without the ring's symmetry (the identity alone) the image is a deviation.
        let identity = vec![vec![0, 1, 2]];
        assert!(!Report::compare_orbits(&[c.clone()], &[g.clone()], &[4], &[identity]).passed());
        // A GPU row that Newton did not settle is listed, not held to the amplitudes.
        let mut far = g.clone();
        (far.amp_x[1], far.shooting) = (2.0, shot(SettledBy::Integrate));
        let r = Report::compare_orbits(&[c], &[far], &[4], &[sym]);
        assert!(r.passed() && r.off_orbit == Some(vec![4]) && r.amp == 0.0, "{r:?}");
        assert!(r
            .render()
            .contains("not settled by Newton on one backend or both at 1 points [4]"));
    }

    /// Rotations and reflections of a uniform bidirectional ring, rotations of a unidirectional
    /// one, the identity alone for a ring with one gyroscope unlike the others.
    #[test]
    fn a_ring_has_the_symmetries_of_its_parameters() {
        use crate::physics::model::{Coupling, Physical};
        let mut m = Physical { n: 4, ..Physical::default() };
        let all = ring_symmetries(&m);
        assert_eq!(all.len(), 8);
        assert!(all.contains(&vec![0, 3, 2, 1]) && all.contains(&vec![1, 2, 3, 0]));
        m.coupling = Coupling::Unidirectional;
        assert_eq!(ring_symmetries(&m).len(), 4);
        m.masses = Some(vec![1.0e-9, 1.0e-9, 1.01e-9, 1.0e-9]);
        assert_eq!(ring_symmetries(&m), vec![vec![0, 1, 2, 3]]);
    }
}
