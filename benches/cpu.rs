//! CPU reference backend throughput in ring-steps per second (one ring advanced one RK4 step,
//! with its observables accumulated) for N = 3 and N = 8, on all cores; and the scan path
//! (`evaluate::points`, what `gyroscan scan` computes: the rows with their Floquet pass, or
//! noisy rows) of a 32 × 32 map over A_d and λ, 100 + 100 periods.
//!
//! `cargo bench --bench cpu`; criterion prints the rate as `thrpt: … Melem/s`, one element
//! being one ring-step.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gyroscan::engine::backend::cpu::CpuBackend;
use gyroscan::engine::bench::bench_grid;
use gyroscan::engine::evaluate::{points, single_runs};
use gyroscan::grid::Grid;

fn bench(c: &mut Criterion) {
    let threads = rayon::current_num_threads();
    let cpu = CpuBackend::new(threads).unwrap();
    let mut group = c.benchmark_group("cpu_ring_steps");
    group.sample_size(10);
    for n in [3, 8] {
        // The workload of `gyroscan bench`: 4096 couplings across λ_c, 50 + 50 periods.
        let grid = bench_grid(n, 4096, 100);
        let ring_steps = gyroscan::physics::plan::ring_steps(&grid.plan, grid.len());
        group.throughput(Throughput::Elements(ring_steps as u64));
        group.bench_function(format!("N={n} threads={threads}"), |b| {
            b.iter(|| single_runs(&cpu, &grid, 0..grid.len()).unwrap())
        });
    }
    group.finish();

    let mut group = c.benchmark_group("cpu_scan");
    group.sample_size(10);
    for (name, extra) in [("floquet", ""), ("noisy", "noise_D = 1.0e-13\n")] {
        let grid = Grid::from_toml(&format!(
            "[model]\nn = 3\nOmega_z = 308.0\n{extra}[axes]\n\
             A_d = {{ from = 1.0e-4, to = 2.0e-3, steps = 32 }}\n\
             lambda = {{ from = -0.90, to = -0.86, steps = 32 }}\n\
             [integration]\ntransient_periods = 100\nmeasure_periods = 100\n"
        ))
        .unwrap();
        let ring_steps = gyroscan::physics::plan::ring_steps(&grid.plan, grid.len());
        group.throughput(Throughput::Elements(ring_steps as u64));
        group.bench_function(format!("32x32 {name} threads={threads}"), |b| {
            b.iter(|| points(&cpu, &grid, 0..grid.len()).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
