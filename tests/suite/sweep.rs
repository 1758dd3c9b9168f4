//! Continuation sweeps: hysteresis where there is bistability, none at the ring's pitchfork.

use gyroscan::grid::Grid;
use gyroscan::physics::classify::classify;
use gyroscan::physics::observables::Observables;

fn sweep(body: &str, direction: &str) -> Vec<Observables> {
    let grid = Grid::from_toml(&format!(
        "{body}\n[integration]\nsweep = \"{direction}\"\nfloquet = false\n"
    ))
    .unwrap();
    gyroscan::engine::evaluate::points(
        &gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap(),
        &grid,
        0..grid.len(),
    )
    .unwrap()
}

/// A strongly stiffening gyroscope (μ = 200, the ring synchronized by λ = 0.5, no rotation)
/// has the Duffing jump: sweeping w_d up stays on the large-amplitude branch past the
/// frequency where sweeping down jumps onto it. The two sweeps agree where only one branch
/// exists.
#[test]
fn duffing_resonance_shows_hysteresis() {
    let body = "[model]\nn = 2\nlambda = 0.5\nOmega_z = 0.0\ncubic = 200.0\n\
                [axes]\ndrive_frequency = { from = 5.0e4, to = 5.6e4, steps = 25 }";
    let (up, down) = (sweep(body, "up"), sweep(body, "down"));
    for i in [0, 24] {
        assert!((up[i].amp_x[0] / down[i].amp_x[0] - 1.0).abs() < 1e-9);
    }
    // w_d = 5.3e4 (point 12): upper branch on the way up, lower on the way down.
    assert!(up[12].amp_x[0] > 3.0 * down[12].amp_x[0], "{} {}", up[12].amp_x[0], down[12].amp_x[0]);
    let differing =
        (0..25).filter(|&i| (up[i].amp_x[0] / down[i].amp_x[0] - 1.0).abs() > 0.1).count();
    assert!((2..=8).contains(&differing), "{differing} points differ");
}

/// The pitchfork of the N = 3 ring is supercritical: sweeping λ up and down gives the same
/// class at every point farther than 1e-4 from λ_c = −0.88365 (no hysteresis).
#[test]
fn ring_pitchfork_has_no_hysteresis() {
    let body = "[axes]\nlambda = { from = -0.886, to = -0.881, steps = 26 }";
    let (up, down) = (sweep(body, "up"), sweep(body, "down"));
    for i in 0..26 {
        let lambda = -0.886 + 0.0002 * i as f64;
        if (lambda - -0.88365).abs() > 1e-4 {
            assert_eq!(classify(&up[i]), classify(&down[i]), "λ = {lambda}");
        }
    }
    assert_ne!(classify(&up[0]), classify(&up[25]));
}
