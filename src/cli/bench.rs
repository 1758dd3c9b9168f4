//! `gyroscan bench`: ring-steps per second of every backend here on the fixed workload.

use super::BenchArgs;
use crate::backend::cpu::CpuBackend;
use crate::backend::Integrator;
use crate::bench::{bench_grid, time};
use crate::error::Error;

pub fn run(args: BenchArgs) -> Result<(), Error> {
    let mut backends: Vec<Box<dyn Integrator>> = Vec::new();
    if !args.no_cpu {
        backends.push(Box::new(CpuBackend::new(args.adapter.threads())?));
    }
    match args.adapter.open_gpu() {
        Ok(g) => backends.push(Box::new(g)),
        Err(e) => println!("gpu: not benchmarked: {e}"),
    }
    println!(
        "workload: {} rings x {} periods x 64 steps (N = 3 and N = 8, observables over half)",
        args.rings, args.periods
    );
    for b in &backends {
        for n in [3, 8] {
            let t = time(b.as_ref(), &bench_grid(n, args.rings, args.periods))?;
            println!(
                "{:<4} N = {n}: {:.3e} ring-steps/s  ({:.3} s)  on {}",
                b.device().kind(),
                t.rate(),
                t.seconds,
                b.describe()
            );
        }
    }
    Ok(())
}
