//! What integrates rings: the [`Integrator`] trait and its implementations, the CPU reference
//! ([`cpu`], f64, every core), the GPU ([`gpu`], WGSL through wgpu, f32) and [`fallback`], the
//! GPU with one retry per failed batch and the CPU behind it. They take rings (a model and a
//! dimensionless start each) and give observables and Floquet multipliers; grids, runs per
//! point and summaries are [`crate::engine::evaluate`]'s.

pub mod cpu;
pub mod fallback;
pub mod gpu;
pub mod lanes;
pub mod transit;

use crate::error::Error;
use crate::physics::floquet::Floquet;
use crate::physics::model::Physical;
use crate::physics::observables::Observables;
use crate::physics::plan::Plan;

/// A backend: integrates rings and the variational equations around their orbits.
/// P(u), the state one period on, and its Jacobian M (the monodromy matrix).
pub type PeriodMap = (Vec<f64>, nalgebra::DMatrix<f64>);

pub trait Integrator: Sync {
    /// Integrate `models` from their dimensionless `states` through the plan's transient and
    /// measurement windows; observables in the order of `models`.
    fn run_rings(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error>;

    /// Leading Floquet multipliers of `models` around the orbits through `states` (each at a
    /// period start), in the order of `models`.
    fn multipliers(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
    ) -> Result<Vec<Floquet>, Error>;

    /// Jacobians of the RK4 flow of `models` over the first `steps` steps of a period (the
    /// monodromy matrices where `steps` is the steps per period) around the orbits through
    /// `states` (each at a period start), 4N × 4N, in the order of `models`: in f64 on the
    /// CPU, in f32 arithmetic on the GPU (the continuation's Newton steps).
    fn jacobians(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
        steps: u32,
    ) -> Result<Vec<nalgebra::DMatrix<f64>>, Error>;

    /// The period map P of `models` from `states` (each at a period start) and its Jacobian,
    /// the monodromy matrix: the state one period later, computed in f64 here, and M from
    /// [`Integrator::jacobians`] (f32 arithmetic on a GPU). What Newton on P(u) − u = 0 takes
    /// ([`crate::engine::orbit`]).
    fn period_maps(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
    ) -> Result<Vec<PeriodMap>, Error> {
        use rayon::prelude::*;
        let period = plan.steps_per_period as u64;
        let ends: Vec<Vec<f64>> = models
            .par_iter()
            .zip(states)
            .map(|(m, s)| crate::physics::floquet::flow(m, plan, s, 0..period))
            .collect();
        let jacobians = self.jacobians(plan, models, states, plan.steps_per_period)?;
        Ok(ends.into_iter().zip(jacobians).collect())
    }

    /// Run `work` on the threads this backend computes on: the CPU backend's pool (so that
    /// `--threads` also holds for the host work of an analysis that drives the backend, such
    /// as the shoot's Newton steps), elsewhere the caller's.
    fn in_pool(&self, work: &mut (dyn FnMut() + Send)) {
        work()
    }

    /// Name of the backend and device, for stderr.
    fn describe(&self) -> String;

    /// The device, for the manifest and the cost estimates.
    fn device(&self) -> Device;

    /// Device problems of this run so far (retries, the switch to the CPU).
    fn warnings(&self) -> Vec<String> {
        Vec::new()
    }

    /// Seconds the device spent in compute passes so far, where it measures them (a GPU
    /// adapter with TIMESTAMP_QUERY); `None` elsewhere.
    fn kernel_seconds(&self) -> Option<f64> {
        None
    }
}

/// What a backend computes on.
#[derive(Clone, Debug)]
pub enum Device {
    /// The f64 reference integrator on `threads` threads.
    Cpu { threads: usize },
    /// A wgpu adapter, and the precision its shaders compute in.
    Gpu(Box<wgpu::AdapterInfo>, gpu::Precision),
}

impl Device {
    pub fn kind(&self) -> &'static str {
        match self {
            Device::Cpu { .. } => "cpu",
            Device::Gpu(..) => "gpu",
        }
    }

    /// Whether this is a GPU adapter of real hardware (not lavapipe, WARP or the like).
    pub fn is_hardware_gpu(&self) -> bool {
        matches!(self, Device::Gpu(info, _) if info.device_type != wgpu::DeviceType::Cpu)
    }
}

/// Which backend to open (`--backend auto` is [`crate::engine::auto`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Choice {
    /// The f64 CPU reference integrator, on all cores.
    Cpu,
    /// WGSL compute shaders through wgpu; an error when no adapter exists.
    Gpu,
}

/// Open the backend `choice` asks for: the CPU on `threads` threads, or the GPU adapter whose
/// name contains `adapter` (the best one without), with the CPU behind it ([`fallback`]).
pub fn select(
    choice: Choice,
    adapter: Option<&str>,
    threads: usize,
    precision: gpu::Precision,
) -> Result<Box<dyn Integrator>, Error> {
    let cpu = cpu::CpuBackend::new(threads)?;
    Ok(match choice {
        Choice::Cpu => Box::new(cpu),
        Choice::Gpu => {
            Box::new(fallback::Fallback::new(gpu::GpuBackend::new_in(adapter, precision)?, cpu))
        }
    })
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
