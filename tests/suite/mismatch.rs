//! Mass mismatch (eq. 8): seeded draws m_j = m (1 + s u_j) and what they do to the ring.

use gyroscan::engine::evaluate::reference_point as run_point;
use gyroscan::grid::Grid;
use gyroscan::physics::model::Physical;

fn grid(body: &str) -> Grid {
    Grid::from_toml(body).unwrap()
}

/// The draws stay inside ±s, follow the seed, and `mass_spread = 0` is the identical ring.
#[test]
fn mass_draws_are_seeded_and_bounded() {
    let masses = |seed: u64| -> Vec<f64> {
        let g = grid(&format!("[model]\nn = 8\nmass_spread = 0.1\n[integration]\nseed = {seed}\n"));
        (0..8).map(|j| g.base.mass_of(j)).collect()
    };
    let (a, b) = (masses(1), masses(2));
    assert_eq!(a, masses(1));
    assert_ne!(a, b);
    for m in a.iter().chain(&b) {
        assert!((0.9e-9..1.1e-9).contains(m), "{m}");
    }
    assert!(a.iter().any(|&m| m < 0.99e-9) && a.iter().any(|&m| m > 1.01e-9), "{a:?}");
    let none = grid("[model]\nmass_spread = 0.0\n");
    assert_eq!(none.base.mass_of(2), Physical::default().mass);
    assert_eq!(run_point(&none, 0), run_point(&grid(""), 0));
}

/// The paper's engineering point: mismatched gyroscopes (±10 %) driven alone respond at
/// scattered resonances and their summed sense output collapses; coupling locks them and
/// brings it back.
#[test]
fn coupling_recovers_the_sense_output_of_mismatched_gyroscopes() {
    let body = |lambda: f64| format!("[model]\nmass_spread = 0.1\nlambda = {lambda}\n");
    let uncoupled = run_point(&grid(&body(0.0)), 0);
    let coupled = run_point(&grid(&body(-0.5)), 0);
    assert!(
        coupled.sense_amplitude > 4.0 * uncoupled.sense_amplitude,
        "coupled {} uncoupled {}",
        coupled.sense_amplitude,
        uncoupled.sense_amplitude
    );
    assert!(coupled.sync_error < 0.2 && uncoupled.sync_error > 1.0);
}

#[test]
fn spread_and_explicit_masses_exclude_each_other() {
    let err = Grid::from_toml("[model]\nmass_spread = 0.1\nmasses = [1e-9, 1e-9, 1e-9]\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("`model.masses`") && err.contains("mass_spread"), "{err}");
    let err = Grid::from_toml("[model]\nmass_spread = 1.5\n").unwrap_err().to_string();
    assert!(err.contains("`model.mass_spread` (line 2): must be a number from 0 up to"), "{err}");
}
