//! Points that blow up (a negative cubic stiffness driven hard) are frozen and flagged with the
//! period at which they were caught; their neighbours in the same batch are untouched.

use gyroscan::engine::backend::gpu::GpuBackend;
use gyroscan::engine::evaluate::reference_point as run_point;
use gyroscan::grid::Grid;
use gyroscan::physics::observables::Status;

const MIXED: &str = "[model]\ncubic = -2000.0\nlambda = 0.5\n\
                     [axes]\nA_d = [1e-4, 2e-2, 2e-4, 5e-2, 3e-4]\n\
                     [integration]\ntransient_periods = 200\nmeasure_periods = 20\n";

#[test]
fn diverging_points_are_flagged_with_their_period_on_the_cpu() {
    let grid = Grid::from_toml(MIXED).unwrap();
    let rows = gyroscan::engine::evaluate::points(
        &gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap(),
        &grid,
        0..5,
    )
    .unwrap();
    let status: Vec<Status> = rows.iter().map(|o| o.status).collect();
    use Status::{Diverged, Ok};
    assert_eq!(status, [Ok, Diverged, Ok, Diverged, Ok]);
    for i in [1, 3] {
        let p = rows[i].diverged_period.unwrap();
        assert!((1..=220).contains(&p), "point {i}: period {p}");
        assert!(rows[i].sync_error.is_nan() && rows[i].floquet.is_none());
    }
    // The harder drive blows up no later than the softer one.
    assert!(rows[3].diverged_period <= rows[1].diverged_period);
    for i in [0, 2, 4] {
        assert_eq!(rows[i].diverged_period, None);
        let alone = run_point(&grid, i);
        assert_eq!(rows[i].amp_x, alone.amp_x, "point {i} is spoilt by its neighbours");
    }
}

#[test]
fn diverging_points_are_flagged_on_the_gpu_too() {
    let gpu = match GpuBackend::new(None) {
        Ok(g) => g,
        Err(e) if std::env::var("GYROSCAN_REQUIRE_GPU").as_deref() == Ok("1") => {
            panic!("GYROSCAN_REQUIRE_GPU=1 but no GPU adapter: {e}")
        }
        Err(e) => return eprintln!("skipping GPU test: {e}"),
    };
    let grid = Grid::from_toml(MIXED).unwrap();
    // Through Backend::run, so with the Floquet pass on the GPU (whose f32 monodromy of a
    // violent orbit may overflow: that once hung the eigenvalue solver).
    let g = gyroscan::engine::evaluate::points(&gpu, &grid, 0..5).unwrap();
    let c = gyroscan::engine::evaluate::points(
        &gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap(),
        &grid,
        0..5,
    )
    .unwrap();
    for i in 0..5 {
        assert_eq!(g[i].status, c[i].status, "point {i}");
        if let (Some(pg), Some(pc)) = (g[i].diverged_period, c[i].diverged_period) {
            // The GPU looks once per chunk of whole periods (at most 2048 steps).
            let chunk = 2048 / 64;
            assert!(pg >= pc && pg <= pc + chunk, "point {i}: gpu {pg}, cpu {pc}");
        }
    }
}
