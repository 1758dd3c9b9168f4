//! GPU backend throughput in ring-steps per second for N = 3 and N = 8 on the first adapter
//! (lavapipe where there is no GPU); prints why and does nothing when no adapter exists.
//!
//! `cargo bench --bench gpu`; criterion prints the rate as `thrpt: … Melem/s`, one element
//! being one ring-step.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gyroscan::engine::backend::gpu::GpuBackend;
use gyroscan::engine::bench::bench_grid;
use gyroscan::engine::evaluate::single_runs;

fn bench(c: &mut Criterion) {
    let gpu = match GpuBackend::new(None) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("gpu bench skipped: {e}");
            return;
        }
    };
    let mut group = c.benchmark_group("gpu_ring_steps");
    group.sample_size(10);
    for n in [3, 8] {
        let grid = bench_grid(n, 4096, 100);
        let ring_steps = gyroscan::physics::plan::ring_steps(&grid.plan, grid.len());
        group.throughput(Throughput::Elements(ring_steps as u64));
        single_runs(&gpu, &grid, 0..64).unwrap();
        group.bench_function(format!("N={n} {}", gpu.adapter_info().name), |b| {
            b.iter(|| single_runs(&gpu, &grid, 0..grid.len()).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
