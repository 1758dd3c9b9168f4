//! CPU reference backend throughput in ring-steps per second (one ring advanced one RK4 step,
//! with its observables accumulated) for N = 3 and N = 8, on all cores.
//!
//! `cargo bench --bench cpu`; criterion prints the rate as `thrpt: … Melem/s`, one element
//! being one ring-step.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gyroscan::backend::cpu::CpuBackend;
use gyroscan::bench::bench_grid;
use gyroscan::evaluate::single_runs;

fn bench(c: &mut Criterion) {
    let threads = rayon::current_num_threads();
    let cpu = CpuBackend::new(threads).unwrap();
    let mut group = c.benchmark_group("cpu_ring_steps");
    group.sample_size(10);
    for n in [3, 8] {
        // The workload of `gyroscan bench`: 4096 couplings across λ_c, 50 + 50 periods.
        let grid = bench_grid(n, 4096, 100);
        let ring_steps = gyroscan::plan::ring_steps(&grid.plan, grid.len());
        group.throughput(Throughput::Elements(ring_steps as u64));
        group.bench_function(format!("N={n} threads={threads}"), |b| {
            b.iter(|| single_runs(&cpu, &grid, 0..grid.len()).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
