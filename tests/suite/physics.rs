//! Physics of the ring against closed forms and the paper (CPU reference integrator, f64).

use gyroscan::physics::integrate::integrate;
use gyroscan::physics::model::{Coupling, Physical};
use gyroscan::physics::observables::{Observables, Status};
use gyroscan::physics::plan::{initial_state, Plan};

fn run(phys: &Physical, plan: &Plan) -> Observables {
    let s0 = initial_state(phys, plan, None);
    let o = integrate::<f64>(phys, plan, &s0);
    assert_eq!(o.status, Status::Ok);
    o
}

/// Complex number as (re, im), enough for the linear closed forms.
#[derive(Clone, Copy)]
struct C(f64, f64);
impl C {
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    fn arg(self) -> f64 {
        self.1.atan2(self.0)
    }
}

/// Steady state of one linear gyroscope (μ = 0) as phasors: x = Im(X e^{i w t}), same for y.
/// With D = κ − m w² + i c w and g = 2 m Ω_z w: D X = A_d + i g Y, D Y = −i g X,
/// so X = A_d D / (D² − g²) and Y = −i g X / D.
fn linear_phasors(p: &Physical) -> (C, C) {
    let w = p.drive_frequency;
    let d = C(p.stiffness - p.mass * w * w, p.damping * w);
    let g = 2.0 * p.mass * p.omega_z * w;
    let d2 = d.mul(d);
    let x = C(p.a_d, 0.0).mul(d).div(C(d2.0 - g * g, d2.1));
    let y = C(0.0, -g).mul(x).div(d);
    (x, y)
}

fn uncoupled_linear() -> Physical {
    Physical { cubic: 0.0, lambda: 0.0, omega_z: 0.0, ..Physical::default() }
}

fn plan(steps_per_period: u32) -> Plan {
    Plan { steps_per_period, transient_periods: 1500, ..Plan::default() }
}

#[test]
fn uncoupled_linear_limit_matches_the_driven_damped_oscillator() {
    let p = uncoupled_linear();
    let (x, _) = linear_phasors(&p);
    let o = run(&p, &plan(64));
    for j in 0..p.n {
        assert!((o.amp_x[j] / x.abs() - 1.0).abs() < 1e-4, "amp_x {} vs {}", o.amp_x[j], x.abs());
        assert!((o.phase_x[j] - x.arg()).abs() < 1e-4 * x.arg().abs(), "phase {}", o.phase_x[j]);
        assert!(o.mean_x[j].abs() < 1e-12 * x.abs());
        // No rotation: the sense axis decays from its perturbation and stays at rest.
        assert!(o.amp_y[j] < 1e-15 * x.abs(), "amp_y {}", o.amp_y[j]);
    }
}

#[test]
fn linear_coriolis_transfer_matches_the_closed_form() {
    let p = Physical { omega_z: 308.0, ..uncoupled_linear() };
    let (x, y) = linear_phasors(&p);
    let o = run(&p, &plan(64));
    assert!((o.amp_x[0] / x.abs() - 1.0).abs() < 1e-4, "amp_x {} vs {}", o.amp_x[0], x.abs());
    assert!((o.amp_y[0] / y.abs() - 1.0).abs() < 1e-4, "amp_y {} vs {}", o.amp_y[0], y.abs());
    assert!((o.phase_x[0] - x.arg()).abs() < 2e-4, "phase_x {} vs {}", o.phase_x[0], x.arg());
    assert!((o.phase_y[0] - y.arg()).abs() < 2e-4, "phase_y {} vs {}", o.phase_y[0], y.arg());
    assert!((o.sense_amplitude / y.abs() - 1.0).abs() < 1e-4);
}

#[test]
fn rk4_error_falls_sixteenfold_when_the_step_halves() {
    let p = uncoupled_linear();
    let exact = linear_phasors(&p).0.abs();
    let err = |spp| (run(&p, &plan(spp)).amp_x[0] - exact).abs();
    let (e32, e64, e128) = (err(32), err(64), err(128));
    for ratio in [e32 / e64, e64 / e128] {
        assert!((13.0..20.0).contains(&ratio), "error ratios {} {}", e32 / e64, e64 / e128);
    }
}

fn fig(lambda: f64) -> Observables {
    run(&Physical { lambda, ..Physical::default() }, &Plan::default())
}

/// Paper, Fig. 6: N = 3, A_d = 1e-3, Ω_z = 308, λ = −0.883 is synchronized.
#[test]
fn fig6_coupling_above_critical_synchronizes() {
    let o = fig(-0.883);
    assert!(o.sync_error < 1e-3, "sync_error {}", o.sync_error);
    for j in 0..3 {
        assert!(o.mean_x[j].abs() < 1e-3 * o.amp_x[j], "mean {}", o.mean_x[j]);
        assert!((o.amp_x[j] / o.amp_x[0] - 1.0).abs() < 1e-9);
        assert!((o.phase_x[j] - o.phase_x[0]).abs() < 1e-9);
    }
    assert!(o.settle < 1e-6, "settle {}", o.settle);
}

/// Paper, Fig. 5: λ = −0.884 oscillates about nonzero means and is not synchronized.
#[test]
fn fig5_coupling_below_critical_buckles() {
    let o = fig(-0.884);
    assert!(o.sync_error > 0.1, "sync_error {}", o.sync_error);
    let spread = o.mean_x.iter().cloned().fold(f64::MIN, f64::max)
        - o.mean_x.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.1 * o.amp_x[0], "means {:?}", o.mean_x);
}

/// The pitchfork sits where the transverse stiffness κ + 3λ + 3μ⟨x²⟩ of the N = 3 ring
/// vanishes, ⟨x²⟩ = a²/2 for the synchronized amplitude a: bisect the simulated boundary and
/// compare.
#[test]
fn critical_coupling_matches_the_transverse_stiffness_estimate() {
    let (mut lo, mut hi) = (-0.885, -0.883);
    while hi - lo > 1e-7 {
        let mid = 0.5 * (lo + hi);
        if fig(mid).sync_error < 1e-3 {
            hi = mid
        } else {
            lo = mid
        }
    }
    let p = Physical::default();
    let a = fig(-0.5).amp_x[0];
    let estimate = -(p.stiffness + 1.5 * p.cubic * a * a) / 3.0;
    assert!((-0.88370..-0.88360).contains(&hi), "lambda_c = {hi}");
    assert!((hi - estimate).abs() < 1e-5, "lambda_c = {hi}, estimate {estimate}");
}

/// The diffusive coupling vanishes on the synchronized state, so neither its strength nor the
/// topology changes it.
#[test]
fn synchronized_state_does_not_depend_on_coupling() {
    let base = fig(-0.5);
    for (lambda, coupling) in [
        (0.5, Coupling::Bidirectional),
        (0.01, Coupling::Unidirectional),
        (-0.01, Coupling::Unidirectional),
    ] {
        let o = run(&Physical { lambda, coupling, ..Physical::default() }, &Plan::default());
        assert!(o.sync_error < 1e-9, "{coupling:?} λ = {lambda}: sync {}", o.sync_error);
        for j in 0..3 {
            assert!((o.amp_x[j] / base.amp_x[j] - 1.0).abs() < 1e-9, "amp {}", o.amp_x[j]);
            assert!((o.phase_x[j] - base.phase_x[j]).abs() < 1e-9, "phase {}", o.phase_x[j]);
            assert!((o.amp_y[j] / base.amp_y[j] - 1.0).abs() < 1e-9);
        }
    }
    assert!(base.sync_error < 1e-9);
}

#[test]
fn explicit_equal_masses_are_the_nominal_mass_and_unequal_masses_desynchronize() {
    let nominal = fig(-0.5);
    let equal = run(
        &Physical { masses: Some(vec![1e-9; 3]), lambda: -0.5, ..Physical::default() },
        &Plan::default(),
    );
    assert_eq!(nominal.amp_x, equal.amp_x);
    let mixed = run(
        &Physical {
            masses: Some(vec![0.95e-9, 1e-9, 1.05e-9]),
            lambda: -0.5,
            ..Physical::default()
        },
        &Plan::default(),
    );
    assert!(mixed.sync_error > 1e-3 && mixed.sync_error.is_finite(), "{}", mixed.sync_error);
}

/// The f32 path (what the GPU computes) stays within the GPU tolerances of the f64 reference.
#[test]
fn f32_integration_tracks_f64() {
    let p = Physical { lambda: -0.5, ..Physical::default() };
    let plan = Plan::default();
    let s0 = initial_state(&p, &plan, None);
    let a = integrate::<f64>(&p, &plan, &s0);
    let b = integrate::<f32>(&p, &plan, &s0);
    for j in 0..3 {
        assert!((b.amp_x[j] / a.amp_x[j] - 1.0).abs() < 1e-4, "{} {}", b.amp_x[j], a.amp_x[j]);
        assert!((b.phase_x[j] - a.phase_x[j]).abs() < 1e-3);
        assert!((b.mean_x[j] - a.mean_x[j]).abs() < 1e-3 * a.amp_x[j]);
    }
}

#[test]
fn runaway_point_is_flagged_not_fatal() {
    // Softening cubic and a large drive: the well is escaped and the state runs off.
    let p = Physical { cubic: -2000.0, a_d: 2e-2, lambda: 0.5, ..Physical::default() };
    let plan = Plan::default();
    let o = integrate::<f64>(&p, &plan, &initial_state(&p, &plan, None));
    assert_eq!(o.status, Status::Diverged);
    assert!(o.sync_error.is_nan());
}

/// A unidirectional ring is non-reciprocal: the transverse modes of N = 3 see a complex
/// stiffness κ + λ(1 − e^{∓2πi/3}), whose imaginary part ±λ sin(2π/3) pumps energy once it
/// beats the damping c w0. Without rotation the synchronized state is stable below
/// λ_f = c w0 / sin(2π/3) ≈ 0.0306 N/m and flutters above it; a stable state's sync error
/// falls with a longer transient, an unstable one's grows.
#[test]
fn unidirectional_ring_flutters_above_the_damping_threshold() {
    let p = Physical::default();
    let w0 = (p.stiffness / p.mass).sqrt();
    let lambda_f = p.damping * w0 / (2.0 * std::f64::consts::PI / 3.0).sin();
    let sync = |factor: f64, transient_periods: u64| {
        let phys = Physical {
            lambda: factor * lambda_f,
            omega_z: 0.0,
            coupling: Coupling::Unidirectional,
            ..Physical::default()
        };
        run(&phys, &Plan { transient_periods, ..Plan::default() }).sync_error
    };
    for factor in [0.8, -0.8] {
        assert!(sync(factor, 2000) < 0.1 * sync(factor, 1000), "{factor} λ_f should be stable");
    }
    for factor in [1.2, -1.2] {
        assert!(sync(factor, 2000) > 3.0 * sync(factor, 1000), "{factor} λ_f should flutter");
    }
}

/// Why the seeded perturbation exists: from an exactly symmetric start (explicit `[initial]`,
/// all gyroscopes at rest) the ring stays synchronized to the last bit even below λ_c, where the
/// default perturbed start buckles.
#[test]
fn symmetric_start_stays_synchronized_where_that_state_is_unstable() {
    use gyroscan::engine::evaluate::reference_point as run_point;
    use gyroscan::grid::Grid;
    let symmetric = Grid::from_toml("[model]\nlambda = -0.884\n[initial]\nx = [0.0, 0.0, 0.0]\n");
    let perturbed = Grid::from_toml("[model]\nlambda = -0.884\n");
    assert_eq!(run_point(&symmetric.unwrap(), 0).sync_error, 0.0);
    assert!(run_point(&perturbed.unwrap(), 0).sync_error > 0.1);
}
