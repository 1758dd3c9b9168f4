//! Backends that integrate the points of a grid. The CPU reference (f64) exists everywhere; the
//! GPU backend (wgpu) is the next issue.

pub mod cpu;

use crate::error::Error;

/// `--backend` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendChoice {
    /// A GPU adapter when one exists, otherwise the CPU (today: always the CPU).
    Auto,
    /// The f64 CPU reference integrator, on all cores.
    Cpu,
    /// WGSL compute shaders through wgpu (not available yet).
    Gpu,
}

/// Which backend computes a scan, as named on stderr.
pub fn select(choice: BackendChoice) -> Result<cpu::CpuBackend, Error> {
    match choice {
        BackendChoice::Auto | BackendChoice::Cpu => Ok(cpu::CpuBackend),
        BackendChoice::Gpu => Err(Error::Backend(
            "--backend gpu: the GPU backend is not implemented yet; use --backend cpu (or auto)"
                .into(),
        )),
    }
}
