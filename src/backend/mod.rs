//! Backends that integrate the points of a grid: the GPU (WGSL through wgpu, f32) where an
//! adapter exists, and the CPU reference (f64) everywhere.

pub mod cpu;
pub mod gpu;
pub mod lanes;

use crate::error::Error;
use crate::grid::Grid;
use crate::observables::{self, Observables};

/// `--backend` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendChoice {
    /// A hardware GPU adapter when one exists, otherwise the CPU (a software adapter such as
    /// lavapipe only when named by --adapter).
    Auto,
    /// The f64 CPU reference integrator, on all cores.
    Cpu,
    /// WGSL compute shaders through wgpu (f32); an error when no adapter exists.
    Gpu,
}

/// The backend a scan runs on.
pub enum Backend {
    Cpu { threads: usize },
    Gpu(Box<gpu::GpuBackend>),
}

/// What `auto` fell back from, to tell the user.
pub struct Selection {
    pub backend: Backend,
    /// Why the GPU is not used, when `auto` chose the CPU.
    pub fallback: Option<String>,
}

/// Open the backend `choice` asks for; `adapter` picks a GPU adapter by name.
pub fn select(
    choice: BackendChoice,
    adapter: Option<&str>,
    threads: usize,
) -> Result<Selection, Error> {
    let cpu = Backend::Cpu { threads };
    match choice {
        BackendChoice::Cpu => Ok(Selection { backend: cpu, fallback: None }),
        BackendChoice::Gpu => Ok(Selection {
            backend: Backend::Gpu(Box::new(gpu::GpuBackend::new(adapter)?)),
            fallback: None,
        }),
        BackendChoice::Auto => match gpu::GpuBackend::new(adapter) {
            // A software rasterizer (lavapipe, WARP) runs on the same cores as the CPU backend,
            // slower and in f32 (README, "Speed"): auto takes it only when named by --adapter.
            Ok(g) if g.adapter_info().device_type == wgpu::DeviceType::Cpu && adapter.is_none() => {
                Ok(Selection {
                    backend: cpu,
                    fallback: Some(format!(
                        "the only GPU adapter is the software one {} (slower here than the CPU backend, and f32; --backend gpu uses it)",
                        gpu::describe_adapter(g.adapter_info())
                    )),
                })
            }
            Ok(g) => Ok(Selection { backend: Backend::Gpu(Box::new(g)), fallback: None }),
            Err(e) if adapter.is_some() => Err(e),
            Err(e) => Ok(Selection { backend: cpu, fallback: Some(e.to_string()) }),
        },
    }
}

impl Backend {
    /// Name of the backend and device, for stderr and the manifest.
    pub fn describe(&self) -> String {
        match self {
            Backend::Cpu { threads } => cpu::CpuBackend.describe(*threads),
            Backend::Gpu(g) => g.describe(),
        }
    }

    /// Where a grid's rows are computed: sweeps always on the CPU reference.
    pub fn describe_for(&self, grid: &Grid) -> String {
        if grid.integration.sweep != crate::sweep::Sweep::None {
            format!(
                "cpu (f64 reference integrator, sweep {} along the last axis)",
                grid.integration.sweep.name()
            )
        } else {
            self.describe()
        }
    }

    /// Device problems of this run (retries, the switch to the CPU), for the manifest.
    pub fn warnings(&self) -> Vec<String> {
        match self {
            Backend::Gpu(g) => g.warnings(),
            Backend::Cpu { .. } => Vec::new(),
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            Backend::Cpu { .. } => "cpu",
            Backend::Gpu(_) => "gpu",
        }
    }

    /// Observables of points `range` of `grid`, in grid order, with the Floquet multipliers of
    /// their final orbits (computed on the CPU in f64 for either backend) unless the grid
    /// turns them off.
    ///
    /// Every run of a point goes to the backend in one batch with the runs of the other points
    /// ([`runs_of`]): its realizations (realization r uses seed + r, see [`realization`]) with
    /// statistics in the row ([`observables::ensemble`]), its seeded starts (the row is start
    /// 0's, with the class counts of all), and with `compare_uncoupled` every realization once
    /// more at λ = 0.
    pub fn run(
        &self,
        grid: &Grid,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<Observables>, Error> {
        if grid.integration.sweep != crate::sweep::Sweep::None {
            return self.run_sweep(grid, range);
        }
        let plan = &grid.integration;
        let runs = crate::integration::runs_per_point(plan) as usize;
        let per_chunk = (CHUNK_RINGS / runs).max(1);
        let mut rows = Vec::with_capacity(range.len());
        let mut start = range.start;
        while start < range.end {
            let end = range.end.min(start + per_chunk);
            let (mut models, mut states) = (Vec::new(), Vec::new());
            for i in start..end {
                for (m, s) in runs_of(grid, i) {
                    models.push(m);
                    states.push(s);
                }
            }
            let out = self.run_rings(plan, &models, &states)?;
            let mut chunk: Vec<Observables> =
                out.chunks(runs).map(|r| summarize(plan, r)).collect();
            if plan.floquet {
                let threads = self.threads();
                match self {
                    Backend::Gpu(g) if !g.has_failed() => {
                        if let Err(e) = add_floquet_gpu(g, grid, start, &mut chunk, threads) {
                            g.warn(format!("{e}; the Floquet pass of the rest runs on the CPU"));
                            g.mark_failed();
                            add_floquet(grid, start, &mut chunk, threads)?;
                        }
                    }
                    _ => add_floquet(grid, start, &mut chunk, threads)?,
                }
            }
            rows.extend(chunk);
            start = end;
        }
        Ok(rows)
    }

    fn threads(&self) -> usize {
        match self {
            Backend::Cpu { threads } => *threads,
            Backend::Gpu(_) => rayon::current_num_threads(),
        }
    }

    /// Integrate `models` from their dimensionless `states` (no Floquet pass), in order.
    pub fn run_rings(
        &self,
        plan: &crate::integration::Integration,
        models: &[crate::model::Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        let cpu = || cpu::CpuBackend.run_rings(plan, models, states, self.threads());
        match self {
            Backend::Cpu { threads } => cpu::CpuBackend.run_rings(plan, models, states, *threads),
            Backend::Gpu(g) if g.has_failed() => cpu(),
            Backend::Gpu(g) => {
                // A lost device, an out-of-memory error or a failed map: retry once, then finish
                // on the CPU; rows already written stay as they are.
                let first = match g.run_rings(plan, models, states) {
                    Ok(rows) => return Ok(rows),
                    Err(e) => e,
                };
                g.warn(format!("{first}; retrying this chunk on the GPU"));
                let retry = g.recover().and_then(|reopened| {
                    if let Some(r) = reopened {
                        g.warn(r);
                    }
                    g.run_rings(plan, models, states)
                });
                match retry {
                    Ok(rows) => Ok(rows),
                    Err(second) => {
                        g.warn(format!("{second}; the rest of the scan runs on the CPU (f64)"));
                        g.mark_failed();
                        cpu()
                    }
                }
            }
        }
    }

    /// [`Backend::run`] of a sweep (one realization, on the CPU reference): with
    /// `initial_conditions = K > 1` the grid runs K times, start r with seed + r; the rows are
    /// those of start 0 with the class counts of all K.
    fn run_sweep(
        &self,
        grid: &Grid,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<Observables>, Error> {
        let plan = &grid.integration;
        let mut runs: Vec<Vec<Observables>> = vec![Vec::new(); range.len()];
        for r in 0..plan.initial_conditions.max(1) {
            let mut g = grid.clone();
            g.integration.seed = plan.seed.wrapping_add(r as u64);
            g.integration.floquet = plan.floquet && r == 0;
            for (p, o) in runs.iter_mut().zip(self.run_once(&g, range.clone())?) {
                p.push(o);
            }
        }
        Ok(runs.iter().map(|r| summarize(plan, r)).collect())
    }

    fn run_once(
        &self,
        grid: &Grid,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<Observables>, Error> {
        let threads = self.threads();
        let all = crate::sweep::run(self, grid, grid.integration.sweep)?;
        let mut rows = all[range.clone()].to_vec();
        if grid.integration.floquet {
            add_floquet(grid, range.start, &mut rows, threads)?;
        }
        Ok(rows)
    }
}

/// Rings per backend call of [`Backend::run`] (runs of all points of one chunk of the grid).
const CHUNK_RINGS: usize = 1 << 18;

/// Every run of point `i`, as (model, dimensionless start): realizations r = 0..R (model and
/// start seeded with seed + r) each with its starts s = 0..K (start seeded with seed + r + s),
/// then with `compare_uncoupled` realization r again at λ = 0.
pub fn runs_of(grid: &Grid, i: usize) -> Vec<(crate::model::Physical, Vec<f64>)> {
    let plan = &grid.integration;
    let point = grid.point(i).model;
    let explicit = grid.initial.as_ref();
    let mut out = Vec::new();
    let seeded = |r: u32| {
        let mut m = point.clone();
        m.mass_seed = plan.seed.wrapping_add(r as u64);
        m
    };
    for r in 0..plan.realizations.max(1) {
        let m = seeded(r);
        for s in 0..plan.initial_conditions.max(1) {
            let seed = m.mass_seed.wrapping_add(s as u64);
            out.push((m.clone(), crate::integration::seeded_state(&m, plan, seed, explicit)));
        }
    }
    if plan.compare_uncoupled {
        for r in 0..plan.realizations.max(1) {
            let mut m = seeded(r);
            m.lambda = 0.0;
            let state = crate::integration::seeded_state(&m, plan, m.mass_seed, explicit);
            out.push((m, state));
        }
    }
    out
}

/// The row of one point from its runs, in the order of [`runs_of`].
fn summarize(plan: &crate::integration::Integration, runs: &[Observables]) -> Observables {
    let count = (plan.realizations.max(1) * plan.initial_conditions.max(1)) as usize;
    let (main, reference) = runs.split_at(count);
    let mut row = if plan.realizations > 1 {
        observables::ensemble(main)
    } else {
        let mut row = main[0].clone();
        if plan.initial_conditions > 1 {
            row.class_counts = crate::classify::class_counts(main);
        }
        row
    };
    if plan.compare_uncoupled {
        let ok: Vec<&Observables> =
            reference.iter().filter(|o| o.status == observables::Status::Ok).collect();
        let phases: Vec<f64> = ok.iter().flat_map(|o| o.window_phases.iter().copied()).collect();
        row.phase_drift_uncoupled = Some(observables::phase_spread(&phases));
        row.phase_jitter_uncoupled = Some(observables::pooled_jitter(&ok));
    }
    row
}

/// The indices of `keys` grouped by equal key, groups in order of first appearance, indices in
/// order within a group: how the backends split rings by shader or lane kernel.
pub fn groups<K: PartialEq>(keys: impl Iterator<Item = K>) -> Vec<(K, Vec<usize>)> {
    let mut out: Vec<(K, Vec<usize>)> = Vec::new();
    for (i, key) in keys.enumerate() {
        match out.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(i),
            None => out.push((key, vec![i])),
        }
    }
    out
}

/// Realization `r` of a grid: seed + r for its initial perturbation, its mass draws and its
/// noise; the Floquet multipliers only for realization 0.
pub fn realization(grid: &Grid, r: u32) -> Grid {
    let mut g = grid.clone();
    let seed = grid.integration.seed.wrapping_add(r as u64);
    g.integration.seed = seed;
    g.base.mass_seed = seed;
    g.integration.floquet = grid.integration.floquet && r == 0;
    g
}

/// Fill in the Floquet multipliers of rows `start..` of `grid` from their final states.
pub fn add_floquet(
    grid: &Grid,
    start: usize,
    rows: &mut [Observables],
    threads: usize,
) -> Result<(), Error> {
    use rayon::prelude::*;
    let pool = cpu::pool(threads)?;
    pool.install(|| {
        rows.par_iter_mut().enumerate().for_each(|(k, o)| {
            let model = grid.point(start + k).model;
            // A noisy orbit has no monodromy: its Floquet columns stay empty.
            if o.status == crate::observables::Status::Ok && model.noise_d == 0.0 {
                o.floquet =
                    Some(crate::floquet::floquet(&model, &grid.integration, &o.final_state));
            }
        })
    });
    Ok(())
}

/// Leading multipliers of `models` around the orbits through `states`, the monodromy matrices
/// integrated on the GPU (f32, one invocation per column, one shader per ring size and
/// topology), the eigenvalues taken on the CPU.
pub fn gpu_multipliers(
    gpu: &gpu::GpuBackend,
    models: &[crate::model::Physical],
    plan: &crate::integration::Integration,
    states: &[&[f64]],
) -> Result<Vec<crate::floquet::Floquet>, Error> {
    use rayon::prelude::*;
    let mut out = vec![None; models.len()];
    for (key, group) in groups(models.iter().map(|m| (m.n, m.coupling))) {
        let ms: Vec<_> = group.iter().map(|&i| models[i].clone()).collect();
        let ss: Vec<&[f64]> = group.iter().map(|&i| states[i]).collect();
        let dim = 4 * key.0;
        let m = gpu.monodromies(&ms, plan, &ss)?;
        let f: Vec<_> = m
            .par_iter()
            .map(|m| {
                let m: Vec<f64> = m.iter().map(|&v| v as f64).collect();
                let m = nalgebra::DMatrix::from_column_slice(dim, dim, &m);
                crate::floquet::leading_within(m, crate::floquet::REAL_TOL_F32)
            })
            .collect();
        for (i, f) in group.into_iter().zip(f) {
            out[i] = Some(f);
        }
    }
    Ok(out.into_iter().map(|f| f.expect("every model is in one group")).collect())
}

/// [`add_floquet`] with the monodromy matrices integrated on the GPU.
pub fn add_floquet_gpu(
    gpu: &gpu::GpuBackend,
    grid: &Grid,
    start: usize,
    rows: &mut [Observables],
    threads: usize,
) -> Result<(), Error> {
    let zeros = vec![0.0; 4 * grid.max_n()];
    let states: Vec<&[f64]> = rows
        .iter()
        .map(|o| {
            if o.final_state.is_empty() {
                &zeros[..4 * o.mean_x.len()]
            } else {
                &o.final_state[..]
            }
        })
        .collect();
    let models: Vec<_> = (start..start + rows.len()).map(|i| grid.point(i).model).collect();
    let f = cpu::pool(threads)?
        .install(|| gpu_multipliers(gpu, &models, &grid.integration, &states))?;
    for ((o, f), m) in rows.iter_mut().zip(f).zip(&models) {
        if o.status == crate::observables::Status::Ok && m.noise_d == 0.0 {
            o.floquet = Some(f);
        }
    }
    Ok(())
}
