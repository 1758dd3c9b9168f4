//! The GPU backend: WGSL compute shaders through wgpu, one invocation per ring, f32 state.
//!
//! Instance, adapter, device, bind-group layout and pipelines (one set per ring size, topology
//! and noise) are built once (`context`); a scan uploads parameters and initial states per
//! batch of rings, chains dispatches of at most [`CHUNK_STEPS`] RK4 steps ([`schedule`]), and
//! reads back only the per-chunk partial sums of the observables ([`layout`]), which the host
//! adds up in f64 (`dispatch`). Retries and the switch to the CPU are not here: they belong
//! to [`super::fallback`].

mod context;
mod dispatch;
mod fault;
pub mod group;
pub mod layout;
pub mod pace;
mod pipelines;
pub mod schedule;
mod submit;
mod transit;
pub mod wgsl;

use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, RwLock};

use rayon::prelude::*;

pub use context::describe_adapter;
use context::Context;
pub use layout::{Chunk, NoiseDraw};
pub use schedule::{pieces, Piece, CHUNK_STEPS};
pub use wgsl::Precision;

use super::{groups, Device, Integrator};
use crate::error::Error;
use crate::physics::floquet::{self, Floquet};
use crate::physics::model::Physical;
use crate::physics::observables::Observables;
use crate::physics::plan::Plan;

/// A wgpu device ready to integrate rings.
pub struct GpuBackend {
    /// The `--adapter` choice, to open the same adapter again after a lost device.
    adapter: Option<String>,
    /// The adapter's info (a device opened again is on the same adapter).
    info: wgpu::AdapterInfo,
    /// The open device; replaced by [`GpuBackend::recover`] when the device was lost.
    context: RwLock<Arc<Context>>,
    /// The float type of its shaders and buffers.
    precision: Precision,
}

impl GpuBackend {
    /// The best adapter that can run compute shaders (discrete GPU first, software last), or the
    /// first whose name contains `adapter` (case-insensitive). `WGPU_BACKEND` limits the APIs.
    pub fn new(adapter: Option<&str>) -> Result<GpuBackend, Error> {
        GpuBackend::new_in(adapter, Precision::F32)
    }

    /// [`GpuBackend::new`] computing in `precision`; f64 needs an adapter with SHADER_F64
    /// (an error naming the adapter otherwise).
    pub fn new_in(adapter: Option<&str>, precision: Precision) -> Result<GpuBackend, Error> {
        let fault = fault::Fault::from_env();
        let context = Context::open(adapter, precision, Arc::new(AtomicUsize::new(0)), fault)?;
        Ok(GpuBackend {
            adapter: adapter.map(String::from),
            info: context.info.clone(),
            context: RwLock::new(Arc::new(context)),
            precision,
        })
    }

    /// The float type it computes in.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    fn context(&self) -> Arc<Context> {
        self.context.read().unwrap().clone()
    }

    /// After a failure: if the device was lost, open the adapter again (the compiled pipelines
    /// go with the old device). Says what it did, for the warnings.
    pub fn recover(&self) -> Result<Option<String>, Error> {
        let old = self.context();
        let Some(why) = old.lost.lock().unwrap().clone() else { return Ok(None) };
        let fresh = Context::open(
            self.adapter.as_deref(),
            self.precision,
            old.read_backs.clone(),
            old.fault,
        )?;
        fresh.pace.set_target(old.pace.target());
        fresh.in_flight.store(
            old.in_flight.load(std::sync::atomic::Ordering::Relaxed),
            std::sync::atomic::Ordering::Relaxed,
        );
        *self.context.write().unwrap() = Arc::new(fresh);
        Ok(Some(format!("the device was lost ({why}); opened {} again", self.info.name)))
    }

    /// Steer the rings per batch so that one dispatch takes about `target` ([`pace`]); `None`
    /// lets every batch be as large as the buffers allow. The default: [`pace::DISPATCH_TARGET`]
    /// on hardware GPUs, none on software adapters.
    pub fn set_dispatch_target(&self, target: Option<std::time::Duration>) {
        self.context().pace.set_target(target.map(|t| t.as_secs_f64()));
    }

    /// Batches of a scan in flight at once: 2 (the default) overlaps the packing, upload,
    /// read-back and reduction of one batch with the device's work on the next; 1 runs each
    /// batch's upload, work and read-back in turn (to measure what the overlap gains). The
    /// rows are the same either way.
    pub fn set_batches_in_flight(&self, batches: usize) {
        assert!(matches!(batches, 1 | 2), "1 or 2 batches in flight, not {batches}");
        self.context().in_flight.store(batches, std::sync::atomic::Ordering::Relaxed);
    }

    /// Batches of rings submitted while the previous batch was still in flight, so far (on
    /// the device opened last).
    pub fn overlapped_batches(&self) -> usize {
        self.context().overlapped.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Buffers read back from the device so far (two per batch of rings and per transient
    /// block): they count the batches a run took.
    pub fn read_backs(&self) -> usize {
        self.context().read_backs.load(std::sync::atomic::Ordering::Relaxed)
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Monodromy matrices (column-major, 4N × 4N, in the backend's precision) of `models` (one ring size
    /// and topology) over one drive period from their dimensionless `states` (at a period
    /// start), one invocation per column. Keep in sync with `monodromy` in src/physics/floquet.rs.
    pub fn monodromies(
        &self,
        models: &[Physical],
        plan: &Plan,
        states: &[&[f64]],
    ) -> Result<Vec<Vec<f64>>, Error> {
        self.context().monodromies(models, plan, states, plan.steps_per_period)
    }

    /// The first `count` draws (step k = 0..count, gyroscope `j`) of the noise stream `key`, as
    /// the shaders compute them in the backend's precision: the two random words and their two
    /// normals (`rng_check` in shaders/noise.wgsl), for comparing with [`crate::physics::model::noise`].
    pub fn noise_draws(&self, key: [u32; 2], j: u32, count: u32) -> Result<Vec<NoiseDraw>, Error> {
        self.context().noise_draws(key, j, count)
    }
}

impl Integrator for GpuBackend {
    /// The rings of each ring size, topology and noise (one shader each) in batches, put back
    /// in order.
    fn run_rings(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        self.context().run_rings(plan, models, states)
    }

    /// The monodromy matrices integrated on the GPU (one shader per ring size and topology),
    /// their eigenvalues taken on the CPU with the tolerance of the precision.
    fn multipliers(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
    ) -> Result<Vec<Floquet>, Error> {
        let mut out = vec![None; models.len()];
        for (key, group) in groups(models.iter().map(|m| (m.n, m.coupling))) {
            let ms: Vec<_> = group.iter().map(|&i| models[i].clone()).collect();
            let ss: Vec<&[f64]> = group.iter().map(|&i| states[i]).collect();
            let dim = 4 * key.0;
            let m = self.monodromies(&ms, plan, &ss)?;
            let tolerance = match self.precision {
                Precision::F32 => floquet::REAL_TOL_F32,
                Precision::F64 => floquet::REAL_TOL,
            };
            let f: Vec<_> = m
                .par_iter()
                .map(|m| {
                    let m = nalgebra::DMatrix::from_column_slice(dim, dim, m);
                    floquet::leading_within(m, tolerance)
                })
                .collect();
            for (i, f) in group.into_iter().zip(f) {
                out[i] = Some(f);
            }
        }
        Ok(out.into_iter().map(|f| f.expect("every model is in one group")).collect())
    }

    /// The flow Jacobians integrated on the GPU (f32, one shader per ring size and topology).
    fn jacobians(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
        steps: u32,
    ) -> Result<Vec<nalgebra::DMatrix<f64>>, Error> {
        let mut out = vec![None; models.len()];
        for (key, group) in groups(models.iter().map(|m| (m.n, m.coupling))) {
            let ms: Vec<_> = group.iter().map(|&i| models[i].clone()).collect();
            let ss: Vec<&[f64]> = group.iter().map(|&i| states[i]).collect();
            let dim = 4 * key.0;
            let m = self.context().monodromies(&ms, plan, &ss, steps)?;
            for (i, m) in group.into_iter().zip(m) {
                out[i] = Some(nalgebra::DMatrix::from_column_slice(dim, dim, &m));
            }
        }
        Ok(out.into_iter().map(|m| m.expect("every model is in one group")).collect())
    }

    fn describe(&self) -> String {
        format!("gpu {} ({})", describe_adapter(&self.info), self.precision.name())
    }

    fn device(&self) -> Device {
        Device::Gpu(Box::new(self.info.clone()), self.precision)
    }

    /// From timestamp queries at the start and end of every compute pass of the device opened
    /// now (a device opened again after a loss starts from 0).
    fn kernel_seconds(&self) -> Option<f64> {
        let c = self.context();
        let ns = c.kernel_ns.load(std::sync::atomic::Ordering::Relaxed);
        c.timestamps.as_ref().map(|_| ns as f64 * 1e-9)
    }
}
