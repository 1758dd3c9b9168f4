//! Solution classes (Table II of the paper) on real runs of the CPU reference.

use gyroscan::engine::evaluate::reference_point as run_point;
use gyroscan::grid::Grid;
use gyroscan::physics::classify::{classify, pattern, Class};
use gyroscan::physics::observables::Observables;

fn point(toml: &str) -> Observables {
    run_point(&Grid::from_toml(toml).unwrap(), 0)
}

fn ring(n: usize, lambda: f64) -> Observables {
    point(&format!("[model]\nn = {n}\nlambda = {lambda}\n"))
}

/// Bisect the coupling where the synchronized state of a ring of N loses stability.
fn critical(n: usize, lo: f64, hi: f64) -> f64 {
    let (mut lo, mut hi) = (lo, hi);
    while hi - lo > 2e-6 {
        let mid = 0.5 * (lo + hi);
        if classify(&ring(n, mid)) == Class::Synchronized {
            hi = mid
        } else {
            lo = mid
        }
    }
    hi
}

/// N = 3 just below λ_c: two equal means and one different (the (a, a, b) solution, D_1).
#[test]
fn three_gyroscopes_split_into_two_alike_and_one_different() {
    let o = ring(3, -0.89);
    assert_eq!(classify(&o), Class::Split);
    let p = pattern(&o);
    assert!(["aab", "aba", "abb"].contains(&p.as_str()), "{p}");
    assert_eq!(classify(&ring(3, -0.88)), Class::Synchronized);
}

/// Even rings buckle into alternating means where κ + 4λ, stiffened by the drive oscillation,
/// turns negative: λ_c ≈ −(κ + 3μa²/2)/4 (the largest eigenvalue of the ring's negative
/// Laplacian is 4 for even N), and just below it the pattern is a standing wave +s, −s, +s, −s.
#[test]
fn even_rings_buckle_into_standing_waves_near_minus_kappa_over_four() {
    let p = gyroscan::physics::model::Physical::default();
    for n in [4, 8] {
        let a = ring(n, -0.5).amp_x[0];
        let estimate = -(p.stiffness + 1.5 * p.cubic * a * a) / 4.0;
        let lc = critical(n, -0.67, -0.66);
        eprintln!("N = {n}: λ_c = {lc:.6}, estimate {estimate:.6}");
        assert!((lc - estimate).abs() < 1e-4, "N = {n}: λ_c = {lc}, estimate {estimate}");
        let below = ring(n, lc - 3e-3);
        assert_eq!(classify(&below), Class::StandingWave, "N = {n}");
        assert_eq!(pattern(&below), "ab".repeat(n / 2));
        assert!(below.mean_x[0].abs() > 0.1 * below.amp_x[0]);
    }
}

/// A unidirectional ring above its flutter threshold leaves the drive period: a torus.
#[test]
fn fluttering_unidirectional_ring_is_unlocked() {
    let toml = |lambda: f64| {
        format!("[model]\ncoupling = \"unidirectional\"\nOmega_z = 0.0\nlambda = {lambda}\n")
    };
    let o = point(&toml(0.1));
    assert_eq!(classify(&o), Class::Unlocked, "period_error {}", o.period_error);
    // Its row has no multipliers: a non-periodic final state is no orbit to have them.
    let grid = Grid::from_toml(&toml(0.1)).unwrap();
    let o = Observables {
        floquet: Some(gyroscan::physics::floquet::floquet(
            &grid.point(0).model,
            &grid.plan,
            &o.final_state,
        )),
        ..o
    };
    let header = gyroscan::output::columns(&grid);
    let row = gyroscan::output::row(&grid, 0, &o);
    let cell = |c: &str| row[header.iter().position(|h| h == c).unwrap()].as_str();
    assert_eq!(
        (cell("floquet_max_abs"), cell("floquet_kind"), cell("class")),
        ("NaN", "", "unlocked")
    );
    let o = point(&toml(0.01));
    assert_eq!(classify(&o), Class::Synchronized);
    assert!(o.period_error < 1e-9, "{}", o.period_error);
}

/// Several seeded starts per point: start 0 is the plain run, the others differ only in the
/// seed, and the fractions per class say where each start ended (here: every start buckles at
/// λ = −0.89, each into an (a, a, b) pattern, and every start synchronizes at λ = −0.87).
#[test]
fn seeded_starts_give_the_fraction_of_each_class() {
    let text = |k: u32| {
        format!("[axes]\nlambda = [-0.89, -0.87]\n[integration]\ninitial_conditions = {k}\n")
    };
    let cpu = gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap();
    let many = Grid::from_toml(&text(8)).unwrap();
    let rows = gyroscan::engine::evaluate::points(&cpu, &many, 0..2).unwrap();
    let one = gyroscan::engine::evaluate::points(&cpu, &Grid::from_toml(&text(1)).unwrap(), 0..2)
        .unwrap();
    let split = Class::ALL.iter().position(|&c| c == Class::Split).unwrap();
    let sync = Class::ALL.iter().position(|&c| c == Class::Synchronized).unwrap();
    assert_eq!(rows[0].class_counts[split], 8, "{:?}", rows[0].class_counts);
    assert_eq!(rows[1].class_counts[sync], 8, "{:?}", rows[1].class_counts);
    assert_eq!(rows[0].mean_x, one[0].mean_x);
    assert!(one[0].class_counts.is_empty());
    // The starts really differ: not every seed picks the same odd gyroscope.
    let patterns: std::collections::BTreeSet<String> = (0..8)
        .map(|r| {
            let g = Grid::from_toml(&format!(
                "[model]\nlambda = -0.89\n[integration]\nseed = {}\n",
                1 + r
            ))
            .unwrap();
            pattern(&run_point(&g, 0))
        })
        .collect();
    assert!(patterns.len() > 1, "{patterns:?}");
}
