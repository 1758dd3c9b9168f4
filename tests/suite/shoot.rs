//! `transient = "shoot"`: each point's periodic orbit by Newton on the period map after a short
//! transient, checked against long integrations, an independent Newton reference and the
//! cases where it must integrate instead.

use gyroscan::engine::backend::cpu::CpuBackend;
use gyroscan::engine::backend::Integrator;
use gyroscan::engine::evaluate::{points, ring_steps_of};
use gyroscan::grid::Grid;
use gyroscan::physics::classify::{classify, pattern, Class};
use gyroscan::physics::observables::{Observables, SettledBy};

const MAP: &str = "[model]\nn = 3\nOmega_z = 308.0\n[axes]\n\
                   A_d = { from = 1.0e-4, to = 2.0e-3, steps = 32 }\n\
                   lambda = { from = -0.90, to = -0.86, steps = 64 }\n[integration]\n";

fn cpu() -> CpuBackend {
    CpuBackend::new(2).unwrap()
}

fn rows(integrator: &dyn Integrator, toml: &str) -> (Grid, Vec<Observables>) {
    let grid = Grid::from_toml(toml).unwrap();
    let rows = points(integrator, &grid, 0..grid.len()).unwrap();
    (grid, rows)
}

fn shooting(o: &Observables) -> gyroscan::physics::observables::Shooting {
    o.shooting.expect("a shoot row says how it settled")
}

/// The example map with `transient = "shoot"` and no transient or window given: a tenth of the
/// fixed 1000-period run's ring-steps (the issue asks for at most 0.2), and at every point
/// farther than 1e-4 from the λ_c that `boundary` bisects the class of a fixed 3000-period run;
/// nearly every point settled by Newton, each in a few evaluations of the period map.
#[test]
fn the_example_map_shoots_to_the_classes_of_long_runs_with_a_fifth_of_the_work() {
    let cpu = cpu();
    let (grid, shot) = rows(&cpu, &format!("{MAP}transient = \"shoot\"\n"));
    let (long_grid, long) = rows(&cpu, &format!("{MAP}transient_periods = 3000\n"));
    let fixed_steps = 2048.0 * 1100.0 * 64.0;
    let steps: f64 = shot.iter().map(|o| ring_steps_of(&grid.plan, o)).sum();
    assert!(steps <= 0.2 * fixed_steps, "{:.3} of the fixed run", steps / fixed_steps);
    let (_, crossings) = gyroscan::analyses::boundary::locus(&long_grid, &cpu).unwrap();
    let lambda_c = |a_d: f64| {
        crossings.iter().find(|c| c.coords[0] == a_d).map(|c| c.lambda_c).expect("a row")
    };
    let mut compared = 0;
    for (i, (s, l)) in shot.iter().zip(&long).enumerate() {
        let p = grid.point(i).model;
        if (p.lambda - lambda_c(p.a_d)).abs() <= 1e-4 {
            continue;
        }
        compared += 1;
        assert_eq!(classify(s), classify(l), "A_d {} λ {}", p.a_d, p.lambda);
    }
    assert!(compared > 1900, "{compared}");
    let by_newton = shot.iter().filter(|o| shooting(o).by == SettledBy::Shoot).count();
    assert!(by_newton >= 2000, "{by_newton} of 2048 by Newton");
    let mean = shot.iter().map(|o| shooting(o).newton_iterations as f64).sum::<f64>() / 2048.0;
    assert!(mean < 15.0, "{mean} evaluations per point");
    for o in shot.iter().filter(|o| shooting(o).by == SettledBy::Shoot) {
        assert!(o.settled && shooting(o).residual < 1e-8, "{:?}", o.shooting);
        // One period per window, on the orbit: the motion repeats to round-off.
        assert!(o.period_error < 1e-8, "{}", o.period_error);
    }
}

/// The grid of one N = 3 point at A_d = 1e-3, Ω_z = 308 and coupling `lambda`, under
/// `integration` (its keys).
fn at(lambda: f64, integration: &str) -> String {
    format!(
        "[model]\nn = 3\nA_d = 1.0e-3\nOmega_z = 308.0\n[axes]\nlambda = [{lambda}]\n\
         [integration]\n{integration}"
    )
}

fn spread(means: &[f64]) -> f64 {
    let mean = means.iter().sum::<f64>() / means.len() as f64;
    (means.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / means.len() as f64).sqrt()
}

/// The independent reference of a buckled N = 3 point: 30000 periods of plain f64 integration
/// from the scan's start (six e-folds of the orientation's relaxation at λ = −0.884), then
/// plain Newton on the period map (exact monodromy every step, no chord, no cap) to 1e-13; the
/// orbit's means over one period and its leading multiplier.
fn reference(grid: &Grid) -> (Vec<f64>, gyroscan::physics::floquet::Floquet) {
    use gyroscan::physics::floquet::{flow, leading, period_map};
    let model = grid.point(0).model;
    let plan = &grid.plan;
    let p = plan.steps_per_period as u64;
    let mut u = flow(
        &model,
        plan,
        &gyroscan::physics::plan::initial_state(&model, plan, None),
        0..30000 * p,
    );
    for _ in 0..20 {
        let (pu, m) = period_map(&model, plan, &u);
        let f = nalgebra::DVector::from_iterator(u.len(), pu.iter().zip(&u).map(|(a, b)| a - b));
        if f.amax() < 1e-13 {
            break;
        }
        let k = m - nalgebra::DMatrix::identity(u.len(), u.len());
        let du = k.lu().solve(&(-f)).expect("a regular M − I");
        u.iter_mut().zip(du.iter()).for_each(|(a, d)| *a += d);
    }
    let (pu, m) = period_map(&model, plan, &u);
    assert!(pu.iter().zip(&u).all(|(a, b)| (a - b).abs() < 1e-12), "the reference converged");
    // Means over one period (in m, as the rows): the samples at every step, as the scan's sums
    // take them.
    let (n, length) = (model.n, model.scales().length);
    let mut means = vec![0.0; n];
    let mut s = u;
    for k in 0..p {
        s = flow(&model, plan, &s, k..k + 1);
        means.iter_mut().zip(&s[..n]).for_each(|(a, x)| *a += x * length / p as f64);
    }
    (means, leading(m))
}

/// Below λ_c (−0.88365) the N = 3 ring's stable state is the buckled (a, a, b) pattern, but its
/// orientation relaxes slowly (multiplier 1 − 2e-4 at −0.884: an e-fold in ~5000 periods). A
/// shoot scan ends on it at −0.884 … −0.890, settled by Newton, with the spread of means and the
/// leading multiplier of an independent reference (30000 periods, then plain Newton): spread to
/// 2e-4 relative, multiplier to 5e-5. The fixed 1000-period run at −0.884 is still on its way.
#[test]
fn below_lambda_c_shooting_reaches_the_slowly_relaxing_buckled_orbit() {
    let cpu = cpu();
    for lambda in [-0.884, -0.885, -0.887, -0.890] {
        let (grid, shot) = rows(&cpu, &at(lambda, "transient = \"shoot\"\nfloquet = true\n"));
        let o = &shot[0];
        let (means, f) = reference(&grid);
        assert!(f.max_abs < 1.0, "the reference is stable: {f:?}");
        assert_eq!(shooting(o).by, SettledBy::Shoot, "λ {lambda}");
        assert!(o.settled, "λ {lambda}");
        assert_eq!(classify(o), Class::Split, "λ {lambda}");
        let (a, b) = (spread(&o.mean_x), spread(&means));
        assert!((a / b - 1.0).abs() < 2e-4, "λ {lambda}: spread {a} vs reference {b}");
        let mu = o.floquet.expect("multipliers in the row").max_abs;
        assert!((mu - f.max_abs).abs() < 5e-5, "λ {lambda}: μ {mu} vs reference {}", f.max_abs);
        // Two of the three alike: (a, a, b) up to the order of the gyroscopes, in the
        // reference to round-off and in the row to 1e-4 of the spread.
        let alike = |m: &[f64]| {
            let mut sorted = m.to_vec();
            sorted.sort_by(f64::total_cmp);
            (sorted[1] - sorted[0]).min(sorted[2] - sorted[1])
        };
        assert!(alike(&means) < 1e-9 * b, "λ {lambda}: reference means {means:?}");
        assert!(alike(&o.mean_x) < 1e-4 * b, "λ {lambda}: means {:?}", o.mean_x);
        assert_eq!(pattern(o), "abb", "λ {lambda}");
        if lambda == -0.884 {
            // Still turning from (0, +s, −s) towards (a, a, b) after 1000 periods.
            let (_, fixed) = rows(&cpu, &at(lambda, ""));
            let gap = alike(&fixed[0].mean_x);
            assert!(gap > 1e-2 * b, "fixed 1000 already there: {:?}", fixed[0].mean_x);
            assert_ne!(pattern(&fixed[0]), "abb");
        }
    }
}

/// Just above λ_c the synchronized orbit is stable, barely (its multiplier within 1e-4 of 1):
/// a shoot scan at λ_c + 2e-5 ends on it, by Newton.
#[test]
fn just_above_lambda_c_shooting_ends_synchronized() {
    let grid = Grid::from_toml(&at(-0.88, "")).unwrap();
    let c = gyroscan::analyses::boundary::locate(
        &grid.point(0).model,
        &grid.plan,
        -0.885,
        -0.882,
        1e-9,
    );
    let (_, shot) = rows(&cpu(), &at(c.lambda_c + 2e-5, "transient = \"shoot\"\n"));
    assert_eq!(classify(&shot[0]), Class::Synchronized, "sync_error {}", shot[0].sync_error);
    assert_eq!(shooting(&shot[0]).by, SettledBy::Shoot);
    assert!(shot[0].settled);
}

/// An exactly symmetric start (every gyroscope at rest at 0) never leaves the synchronized
/// subspace, under integration or Newton: below λ_c the row reports the synchronized saddle and
/// its unstable multiplier, settled by Newton, as integration reports it.
#[test]
fn a_symmetric_start_reports_the_saddle_it_cannot_leave() {
    let toml =
        |integration: &str| format!("{}[initial]\nx = [0.0, 0.0, 0.0]\n", at(-0.884, integration));
    let cpu = cpu();
    let (_, shot) = rows(&cpu, &toml("transient = \"shoot\"\nfloquet = true\n"));
    let (_, fixed) = rows(&cpu, &toml("floquet = true\n"));
    for o in [&shot[0], &fixed[0]] {
        assert_eq!(classify(o), Class::Synchronized, "sync_error {}", o.sync_error);
        assert!(o.floquet.unwrap().max_abs > 1.0, "{:?}", o.floquet);
    }
    assert_eq!(shooting(&shot[0]).by, SettledBy::Shoot);
    let (a, b) = (shot[0].floquet.unwrap().max_abs, fixed[0].floquet.unwrap().max_abs);
    assert!((a - b).abs() < 1e-6, "μ {a} vs {b}");
    assert!((shot[0].amp_x[0] / fixed[0].amp_x[0] - 1.0).abs() < 1e-6);
}

/// A unidirectional ring above its flutter threshold has no stable orbit of the drive period
/// (a torus): Newton gives up or finds the unstable one, the ring integrates instead and its
/// row says so, unlocked as under `fixed`.
#[test]
fn a_fluttering_ring_integrates_and_says_so() {
    let toml = |integration: &str| {
        format!(
            "[model]\ncoupling = \"unidirectional\"\nOmega_z = 0.0\n[axes]\nlambda = [0.1]\n\
             [integration]\n{integration}"
        )
    };
    let cpu = cpu();
    let (_, shot) = rows(&cpu, &toml("transient = \"shoot\"\n"));
    let (_, fixed) = rows(&cpu, &toml(""));
    assert_eq!(classify(&fixed[0]), Class::Unlocked);
    assert_eq!(classify(&shot[0]), Class::Unlocked, "period_error {}", shot[0].period_error);
    assert_eq!(shooting(&shot[0]).by, SettledBy::Integrate);
}

/// Noise leaves no periodic orbit: a noisy point integrates exactly as `fixed` does (1000
/// transient periods, 100 measured), the same row bit for bit but for how it settled.
#[test]
fn noisy_points_integrate_as_fixed_does() {
    let toml = |integration: &str| {
        format!("[axes]\nnoise_D = [1e-14]\nlambda = [-0.9, -0.7]\n[integration]\n{integration}")
    };
    let cpu = cpu();
    let (_, shot) = rows(&cpu, &toml("transient = \"shoot\"\n"));
    let (_, fixed) = rows(&cpu, &toml(""));
    for (s, f) in shot.iter().zip(&fixed) {
        assert_eq!(shooting(s).by, SettledBy::Integrate);
        assert_eq!(format!("{:?}", Observables { shooting: None, ..s.clone() }), format!("{f:?}"));
    }
}

/// The same grid gives the same rows whatever the threads and the chunks it is cut into.
#[test]
fn shoot_rows_do_not_depend_on_threads_or_chunks() {
    let toml = "[model]\nn = 3\nOmega_z = 308.0\n[axes]\nA_d = [5e-4, 1e-3, 2e-3]\n\
                lambda = { from = -0.89, to = -0.878, steps = 7 }\n[integration]\ntransient = \"shoot\"\n";
    let grid = Grid::from_toml(toml).unwrap();
    let whole = points(&CpuBackend::new(1).unwrap(), &grid, 0..grid.len()).unwrap();
    let two = CpuBackend::new(2).unwrap();
    let mut cut = points(&two, &grid, 0..5).unwrap();
    cut.extend(points(&two, &grid, 5..grid.len()).unwrap());
    // Debug text: bit for bit, NaN cells included.
    assert_eq!(format!("{whole:?}"), format!("{cut:?}"));
}

/// A sweep shoots each point from the previous point's orbit: the stiff Duffing ring's
/// hysteresis (tests/sweep.rs) comes out as under `fixed`, every amplitude within 1e-5 of the
/// fixed sweep's, at under a fifth of its ring-steps; where the branch ends (the jump) Newton
/// loses it and the ring integrates.
#[test]
fn a_sweep_shoots_along_the_branch_and_keeps_the_hysteresis() {
    let body = |direction: &str, transient: &str| {
        format!(
            "[model]\nn = 2\nlambda = 0.5\nOmega_z = 0.0\ncubic = 200.0\n\
             [axes]\ndrive_frequency = {{ from = 5.0e4, to = 5.6e4, steps = 25 }}\n\
             [integration]\nsweep = \"{direction}\"\ntransient = \"{transient}\"\n"
        )
    };
    let cpu = cpu();
    for direction in ["up", "down"] {
        let (grid, shot) = rows(&cpu, &body(direction, "shoot"));
        let (_, fixed) = rows(&cpu, &body(direction, "fixed"));
        for (i, (s, f)) in shot.iter().zip(&fixed).enumerate() {
            let gap = (s.amp_x[0] / f.amp_x[0] - 1.0).abs();
            assert!(gap < 1e-5, "{direction} point {i}: {} vs {}", s.amp_x[0], f.amp_x[0]);
        }
        let steps: f64 = shot.iter().map(|o| ring_steps_of(&grid.plan, o)).sum();
        assert!(steps < 0.2 * 25.0 * 1100.0 * 64.0, "{steps}");
        let by_newton = shot.iter().filter(|o| shooting(o).by == SettledBy::Shoot).count();
        assert!(by_newton >= 22, "{direction}: {by_newton} of 25 by Newton");
    }
}

/// Past N = 64 Newton costs more than integrating (the monodromy's 4N + 1 columns, the LU of
/// 4N × 4N): an N = 80 ring integrates as `auto` does, the same row but for how it settled.
#[test]
fn large_rings_integrate_as_auto_does() {
    let toml = |transient: &str| {
        format!("[model]\nn = 80\n[axes]\nlambda = [-0.5]\n[integration]\ntransient = \"{transient}\"\n")
    };
    let cpu = cpu();
    let (_, shot) = rows(&cpu, &toml("shoot"));
    let (_, auto) = rows(&cpu, &toml("auto"));
    assert_eq!(shooting(&shot[0]).by, SettledBy::Integrate);
    assert_eq!(
        format!("{:?}", Observables { shooting: None, ..shot[0].clone() }),
        format!("{:?}", auto[0])
    );
}

/// A measurement for README, not a check (run it with `cargo test --release --test shoot --
/// --ignored --nocapture`): Newton with no transient at all, started from each stable
/// mean-value equilibrium of the averaged equations (`equilibria`, x_j the means, everything
/// else 0), below λ_c on the N = 3 map: how often it converges, in how many evaluations, onto
/// what. Asserts only that it ran.
#[test]
#[ignore]
fn newton_from_the_mean_value_equilibria_with_no_transient() {
    use gyroscan::engine::orbit::{Newton, Outcome};
    use gyroscan::physics::floquet::{leading, period_map};
    let (mut tried, mut converged, mut stable, mut evaluations) = (0, 0, 0, 0u32);
    let mut found = std::collections::BTreeMap::new();
    for a_d in [5e-4, 1e-3, 2e-3] {
        for k in 0..8 {
            let lambda = -0.90 + 0.002 * k as f64;
            let grid = Grid::from_toml(&format!(
                "[model]\nn = 3\nOmega_z = 308.0\nA_d = {a_d}\nlambda = {lambda}\n[integration]\n"
            ))
            .unwrap();
            let model = grid.point(0).model;
            let length = model.scales().length;
            for e in gyroscan::analyses::equilibria::solve(3, model.stiffness, model.cubic, lambda)
            {
                if !e.stable() {
                    continue;
                }
                tried += 1;
                let mut u = vec![0.0; 12];
                u[..3].iter_mut().zip(&e.x).for_each(|(a, x)| *a = x / length);
                let mut newton = Newton::new(u);
                let outcome = loop {
                    let (pu, m) = period_map(&model, &grid.plan, &newton.u);
                    let m = newton.needs_jacobian().then_some(m);
                    match newton.take(&pu, m) {
                        Outcome::Continue if newton.evaluations < 40 => {}
                        o => break o,
                    }
                };
                evaluations += newton.evaluations;
                if let Outcome::Converged { m, .. } = outcome {
                    converged += 1;
                    let f = leading(m);
                    stable += (f.max_abs < 1.0) as u32;
                    let x = &newton.u[..3];
                    let spread = x.iter().cloned().fold(f64::MIN, f64::max)
                        - x.iter().cloned().fold(f64::MAX, f64::min);
                    let kind = if spread < 1e-6 { "synchronized" } else { "buckled" };
                    *found.entry((e.pattern(), kind, f.max_abs < 1.0)).or_insert(0) += 1;
                }
            }
        }
    }
    eprintln!(
        "{tried} stable equilibria: {converged} converged ({stable} onto a stable orbit), {:.1} evaluations each; (equilibrium pattern, orbit, stable): {found:?}",
        evaluations as f64 / tried as f64
    );
    assert!(tried > 0);
}
