//! Realizations, colored noise and phase drift (eq. 8): what a row of a robustness scan means.

use gyroscan::engine::evaluate::reference_point as run_point;
use gyroscan::grid::Grid;
use gyroscan::physics::observables::{phase_spread, Observables};

fn grid(body: &str) -> Grid {
    Grid::from_toml(body).unwrap()
}

fn cpu(g: &Grid) -> Vec<Observables> {
    gyroscan::engine::evaluate::points(
        &gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap(),
        g,
        0..g.len(),
    )
    .unwrap()
}

const SHORT: &str = "transient_periods = 200\nmeasure_periods = 40\nwindows = 4\n";

/// With no mass spread and no noise, a noise axis's zero rows are the deterministic rows, bit
/// for bit, although their neighbours in the batch are noisy.
#[test]
fn zero_noise_rows_equal_the_deterministic_scan() {
    let noisy = grid(&format!(
        "[model]\nmass_spread = 0\n[axes]\nnoise_D = [0, 1e-14]\nlambda = [-0.9, -0.7]\n[integration]\n{SHORT}"
    ));
    let plain = grid(&format!("[axes]\nlambda = [-0.9, -0.7]\n[integration]\n{SHORT}"));
    let (a, b) = (cpu(&noisy), cpu(&plain));
    assert_eq!(a[0], b[0]);
    assert_eq!(a[1], b[1]);
    assert_ne!(a[2].amp_y, b[0].amp_y, "the noisy row must differ");
}

/// Realization r of a point is the single run with seed + r (its own start, masses and noise),
/// and the row holds their mean, standard deviation and pooled phase drift.
#[test]
fn realizations_are_the_runs_with_seed_plus_r() {
    let body = |seed: u64, extra: &str| {
        format!(
            "[model]\nOmega_z = 100\nmass_spread = 0.1\nnoise_D = 1e-14\ntau_c = 1e-3\n\
             [integration]\n{SHORT}seed = {seed}\n{extra}"
        )
    };
    let row = &cpu(&grid(&body(5, "realizations = 3\n")))[0];
    let runs: Vec<Observables> = (5..8).map(|s| run_point(&grid(&body(s, "")), 0)).collect();
    let e = row.ensemble.as_ref().expect("several realizations give statistics");
    assert_eq!((e.ok, e.total), (3, 3));
    let names = Observables::numeric_names(3);
    let k = names.iter().position(|c| c == "sense_amplitude").unwrap();
    let xs: Vec<f64> = runs.iter().map(|o| o.sense_amplitude).collect();
    let mean = xs.iter().sum::<f64>() / 3.0;
    let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert!((e.mean[k] - mean).abs() <= 1e-15 * mean, "{} vs {mean}", e.mean[k]);
    assert!((e.std[k] - std).abs() <= 1e-12 * std, "{} vs {std}", e.std[k]);
    assert!(std > 0.01 * mean, "the realizations should differ: {xs:?}");
    let pooled: Vec<f64> = runs.iter().flat_map(|o| o.window_phases.clone()).collect();
    assert_eq!(pooled.len(), 12);
    assert_eq!(row.phase_drift, phase_spread(&pooled));
    let jitter2: f64 = runs.iter().map(|o| phase_spread(&o.window_phases).powi(2)).sum();
    assert!((row.phase_jitter - (jitter2 / 3.0).sqrt()).abs() < 1e-15);
    assert!(row.phase_jitter < row.phase_drift, "the mass draws add to the temporal spread");
    // The masses of realization r are those of the grid with seed 5 + r.
    let g = grid(&body(6, ""));
    let runs = gyroscan::engine::evaluate::runs_of(&grid(&body(5, "realizations = 3\n")), 0);
    assert_eq!(runs.len(), 3);
    assert_eq!(runs[1].0.mass_of(2), g.point(0).model.mass_of(2));
}

/// `compare_uncoupled` is the same realizations at λ = 0, and at λ = 0 the ratio is 1.
#[test]
fn uncoupled_reference_is_the_lambda_zero_ensemble() {
    let body = |lambda: &str, extra: &str| {
        format!(
            "[model]\nOmega_z = 100\nmass_spread = 0.1\n[axes]\nlambda = {lambda}\n\
             [integration]\n{SHORT}realizations = 3\n{extra}"
        )
    };
    let rows = cpu(&grid(&body("[-0.65, 0.0]", "compare_uncoupled = true\n")));
    let zero = cpu(&grid(&body("[0.0]", "")));
    for row in &rows {
        assert_eq!(row.phase_drift_uncoupled, Some(zero[0].phase_drift));
        assert_eq!(row.phase_jitter_uncoupled, Some(zero[0].phase_jitter));
    }
    assert_eq!(rows[1].phase_drift, zero[0].phase_drift);
}

/// Strong noise on the sense axes makes the summed output's phase wander between windows;
/// without noise (one realization, no spread) it is steady.
#[test]
fn noise_makes_the_sense_phase_drift() {
    let body = |d: f64| {
        format!(
            "[model]\nOmega_z = 100\nlambda = -0.65\nnoise_D = {d}\ntau_c = 1e-4\n\
             [integration]\ntransient_periods = 800\nmeasure_periods = 200\nwindows = 20\n"
        )
    };
    let quiet = run_point(&grid(&body(0.0)), 0);
    let noisy = run_point(&grid(&body(1e-14)), 0);
    // What is left of the transient after 800 periods (decay time 2m/c ≈ 32 periods): ~e⁻²⁵.
    assert!(quiet.phase_drift < 1e-6, "quiet drift {}", quiet.phase_drift);
    assert!(
        noisy.phase_drift > 100.0 * quiet.phase_drift.max(1e-7),
        "noisy drift {} quiet {}",
        noisy.phase_drift,
        quiet.phase_drift
    );
}
