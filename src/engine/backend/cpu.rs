//! The CPU reference backend: every ring integrated in f64, rings spread over `threads` cores
//! in groups of [`LANES`] rings per kernel call (see [`super::lanes`]). Results come back in
//! the order given, the same bytes whatever the number of threads.

use rayon::prelude::*;

use super::lanes::{integrate_lanes, LANES};
use super::{Device, Integrator};
use crate::error::Error;
use crate::physics::floquet::{self, Floquet};
use crate::physics::model::Physical;
use crate::physics::observables::Observables;
use crate::physics::plan::{Plan, Transient};

pub struct CpuBackend {
    threads: usize,
    pool: rayon::ThreadPool,
}

impl CpuBackend {
    /// The CPU backend on `threads` worker threads.
    pub fn new(threads: usize) -> Result<CpuBackend, Error> {
        Ok(CpuBackend { threads, pool: pool(threads)? })
    }

    /// Run `work` on this backend's threads (what its parallel iterators then use).
    pub fn install<R: Send>(&self, work: impl FnOnce() -> R + Send) -> R {
        self.pool.install(work)
    }
}

impl Integrator for CpuBackend {
    /// Groups of up to [`LANES`] consecutive rings of one ring size and topology, all noisy or
    /// all noiseless, per kernel call, the groups spread over the threads; adaptive transients
    /// through [`super::transit`].
    fn run_rings(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        if plan.transient == Transient::Auto {
            return Ok(self.pool.install(|| super::transit::run(plan, models, states)));
        }
        let group = LANES;
        let mut starts: Vec<usize> = Vec::new();
        let key = |m: &Physical| (m.n, m.coupling, m.noise_d != 0.0);
        for (i, m) in models.iter().enumerate() {
            let same = i > 0 && key(m) == key(&models[i - 1]);
            if !same || starts.last().is_some_and(|&s| i - s == group) {
                starts.push(i);
            }
        }
        let ends: Vec<usize> = starts.iter().skip(1).copied().chain([models.len()]).collect();
        let groups: Vec<Vec<Observables>> = self.pool.install(|| {
            starts
                .into_par_iter()
                .zip(ends)
                .map(|(a, b)| integrate_lanes(&models[a..b], plan, &states[a..b]))
                .collect()
        });
        Ok(groups.into_iter().flatten().collect())
    }

    /// f64 monodromy matrices, rings in parallel.
    fn multipliers(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
    ) -> Result<Vec<Floquet>, Error> {
        Ok(self.pool.install(|| {
            models.par_iter().zip(states).map(|(m, s)| floquet::floquet(m, plan, s)).collect()
        }))
    }

    /// f64 flow Jacobians, rings in parallel.
    fn jacobians(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
        steps: u32,
    ) -> Result<Vec<nalgebra::DMatrix<f64>>, Error> {
        Ok(self.pool.install(|| {
            models
                .par_iter()
                .zip(states)
                .map(|(m, s)| floquet::flow_map(m, plan, s, 0..steps as u64).1)
                .collect()
        }))
    }

    /// f64 period maps and monodromies in one pass (the orbit stepped with its tangents),
    /// rings in parallel.
    fn period_maps(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
    ) -> Result<Vec<super::PeriodMap>, Error> {
        Ok(self.pool.install(|| {
            models.par_iter().zip(states).map(|(m, s)| floquet::period_map(m, plan, s)).collect()
        }))
    }

    fn in_pool(&self, work: &mut (dyn FnMut() + Send)) {
        self.pool.install(work)
    }

    fn describe(&self) -> String {
        format!("cpu (f64 reference integrator, {} threads)", self.threads)
    }

    fn device(&self) -> Device {
        Device::Cpu { threads: self.threads }
    }
}

/// A pool of `threads` worker threads.
pub fn pool(threads: usize) -> Result<rayon::ThreadPool, Error> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Backend(format!("cannot start {threads} CPU threads: {e}")))
}
