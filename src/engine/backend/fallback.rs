//! The GPU with the CPU behind it: a failed batch of rings or of monodromy matrices (a lost
//! device, an out-of-memory error, a failed map) is retried once on the GPU, the device opened
//! again first when it was lost; when the retry fails too, this batch and the rest of the run
//! go to the CPU reference. Rows already computed stay as they are; every step is recorded in
//! [`Integrator::warnings`]. Every command that integrates on the GPU gets this.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use super::cpu::CpuBackend;
use super::gpu::GpuBackend;
use super::{Device, Integrator};
use crate::error::Error;
use crate::physics::floquet::Floquet;
use crate::physics::model::Physical;
use crate::physics::observables::Observables;
use crate::physics::plan::Plan;

pub struct Fallback {
    gpu: GpuBackend,
    cpu: CpuBackend,
    /// Set once the GPU failed for good: the rest of the run goes to the CPU.
    failed: AtomicBool,
    /// What went wrong with the device, for stderr and the manifest.
    warnings: Mutex<Vec<String>>,
}

impl Fallback {
    pub fn new(gpu: GpuBackend, cpu: CpuBackend) -> Fallback {
        Fallback { gpu, cpu, failed: AtomicBool::new(false), warnings: Mutex::new(Vec::new()) }
    }

    fn warn(&self, message: String) {
        self.warnings.lock().unwrap().push(message);
    }

    fn has_failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }

    /// `on_gpu`, retried once after a failure (the device opened again first when it was
    /// lost); when the retry fails too, `on_cpu`, and every later call goes to the CPU.
    fn attempt<R>(
        &self,
        on_gpu: impl Fn() -> Result<R, Error>,
        on_cpu: impl FnOnce() -> Result<R, Error>,
    ) -> Result<R, Error> {
        if self.has_failed() {
            return on_cpu();
        }
        let first = match on_gpu() {
            Ok(r) => return Ok(r),
            Err(e) => e,
        };
        self.warn(format!("{first}; retrying this chunk on the GPU"));
        let retry = self.gpu.recover().and_then(|reopened| {
            if let Some(r) = reopened {
                self.warn(r);
            }
            on_gpu()
        });
        match retry {
            Ok(r) => Ok(r),
            Err(second) => {
                self.warn(format!("{second}; the rest of the scan runs on the CPU (f64)"));
                self.failed.store(true, Ordering::Relaxed);
                on_cpu()
            }
        }
    }
}

impl Integrator for Fallback {
    fn run_rings(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        self.attempt(
            || self.gpu.run_rings(plan, models, states),
            || self.cpu.run_rings(plan, models, states),
        )
    }

    fn multipliers(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
    ) -> Result<Vec<Floquet>, Error> {
        self.attempt(
            || self.gpu.multipliers(plan, models, states),
            || self.cpu.multipliers(plan, models, states),
        )
    }

    fn jacobians(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
        steps: u32,
    ) -> Result<Vec<nalgebra::DMatrix<f64>>, Error> {
        self.attempt(
            || self.gpu.jacobians(plan, models, states, steps),
            || self.cpu.jacobians(plan, models, states, steps),
        )
    }

    /// The CPU's pool, the one its fallback runs on.
    fn in_pool(&self, work: &mut (dyn FnMut() + Send)) {
        self.cpu.in_pool(work)
    }

    /// The GPU's name: what computes the rows unless [`Integrator::warnings`] says otherwise.
    fn describe(&self) -> String {
        self.gpu.describe()
    }

    fn device(&self) -> Device {
        self.gpu.device()
    }

    fn kernel_seconds(&self) -> Option<f64> {
        self.gpu.kernel_seconds()
    }

    fn warnings(&self) -> Vec<String> {
        self.warnings.lock().unwrap().clone()
    }
}
