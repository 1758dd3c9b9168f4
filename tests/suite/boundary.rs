//! `gyroscan boundary`: the Floquet locus of the pitchfork against simulation and the scan.

use crate::common;

use std::fs;

use gyroscan::analyses::boundary::{locate, locus};
use gyroscan::engine::backend::cpu::CpuBackend;
use gyroscan::grid::Grid;
use gyroscan::physics::classify::{classify, Class};
use gyroscan::physics::floquet::Kind;
use gyroscan::physics::model::{Coupling, Physical};
use gyroscan::physics::plan::Plan;

/// N = 3, A_d = 1e-3, Ω_z = 308: the multiplier that crosses is real and positive (a
/// pitchfork), at the λ_c the simulation finds (−0.8836538 with a 3000-period transient,
/// tests/physics.rs) and the transverse-stiffness estimate predicts.
#[test]
fn floquet_critical_coupling_matches_simulation_and_estimate() {
    let c = locate(&Physical::default(), &Plan::default(), -0.885, -0.882, 1e-8);
    assert_eq!(c.kind, Some(Kind::RealPositive));
    assert!((c.lambda_c - -0.8836538).abs() < 1e-5, "λ_c = {}", c.lambda_c);
    assert!(
        (c.lambda_c - c.linear_estimate).abs() < 1e-5,
        "{} vs {}",
        c.lambda_c,
        c.linear_estimate
    );
    assert!(c.bracket_width <= 1e-8);
}

/// The unidirectional ring loses its synchronized state to a complex pair (a torus), near the
/// flutter estimate c w0 / sin(2π/3) of the damped linear modes (no rotation), but not at it:
/// the thresholds are asymmetric, +0.0308391 and −0.0303370, each about 0.8 % off the estimate
/// (an independent Floquet computation gave +0.0308387 and −0.0303366).
#[test]
fn unidirectional_ring_loses_synchronization_to_a_torus() {
    let p = Physical { coupling: Coupling::Unidirectional, omega_z: 0.0, ..Physical::default() };
    let w0 = (p.stiffness / p.mass).sqrt();
    let lambda_f = p.damping * w0 / (2.0 * std::f64::consts::PI / 3.0).sin();
    let up = locate(&p, &Plan::default(), 0.0, 0.1, 1e-8);
    let down = locate(&p, &Plan::default(), -0.1, 0.0, 1e-8);
    for (c, want) in [(&up, 0.0308391), (&down, -0.0303370)] {
        assert_eq!(c.kind, Some(Kind::Complex));
        assert!((c.lambda_c - want).abs() < 1e-6, "λ_c = {}, want {want}", c.lambda_c);
        let off = c.lambda_c.abs() / lambda_f - 1.0;
        assert!((0.005..0.012).contains(&off.abs()), "{off} off the estimate {lambda_f}");
    }
}

/// The locus of `boundary` separates the classes of `scan` over the same grid: every point
/// farther than 1e-4 below λ_c is not synchronized, every point farther above is.
#[test]
fn locus_agrees_with_the_class_boundary_of_the_scan() {
    let grid = Grid::from_toml(
        "[axes]\nA_d = [2e-4, 1e-3, 1.8e-3]\nlambda = { from = -0.887, to = -0.882, steps = 26 }\n\
         [integration]\nfloquet = false\n[boundary]\ntolerance = 1e-7\n",
    )
    .unwrap();
    let cpu = CpuBackend::new(2).unwrap();
    let (_, rows) = locus(&grid, &cpu).unwrap();
    let scan = gyroscan::engine::evaluate::single_runs(&cpu, &grid, 0..grid.len()).unwrap();
    let steps = grid.axes[1].steps;
    let mut checked = 0;
    for (r, crossing) in rows.iter().enumerate() {
        assert_eq!(crossing.kind, Some(Kind::RealPositive));
        for k in 0..steps {
            let i = r * steps + k;
            let lambda = grid.point(i).model.lambda;
            let synchronized = classify(&scan[i]) == Class::Synchronized;
            if lambda < crossing.lambda_c - 1e-4 {
                assert!(!synchronized, "A_d row {r}, λ = {lambda}, λ_c = {}", crossing.lambda_c);
                checked += 1;
            } else if lambda > crossing.lambda_c + 1e-4 {
                assert!(synchronized, "A_d row {r}, λ = {lambda}, λ_c = {}", crossing.lambda_c);
                checked += 1;
            }
        }
    }
    assert!(checked > 60, "{checked}");
}

#[test]
fn boundary_command_writes_the_locus_and_refuses_a_grid_without_lambda() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(
        dir.path().join("f.toml"),
        "[axes]\nOmega_z = [0.0, 600.0]\nlambda = [-0.89, -0.87]\n[boundary]\ntolerance = 1e-6\n",
    )
    .unwrap();
    fs::write(dir.path().join("bad.toml"), "[axes]\nOmega_z = [0.0, 600.0]\n").unwrap();
    let run = |args: &[&str]| common::gyroscan(dir.path(), args);
    let o = run(&["boundary", "--grid", "f.toml", "--along", "lambda"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = fs::read_to_string(dir.path().join("f.boundary.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "Omega_z,lambda_c,bracket_width,multiplier_kind,lambda_c_linear_estimate");
    assert_eq!(lines.len(), 3);
    assert!(lines.iter().skip(1).all(|l| l.contains(",real_positive,")), "{text}");
    let o = run(&["boundary", "--grid", "bad.toml", "--along", "lambda"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no `lambda` axis"));
    assert!(!dir.path().join("bad.boundary.csv").exists());
}

/// The boundary along another parameter: at λ = −0.884 the synchronized state is a saddle for
/// small drives and stable for large ones (λ_c falls with A_d); the critical A_d bisected along
/// A_d is where λ_c, bisected along λ at that A_d, is −0.884 again.
#[test]
fn the_boundary_along_a_d_is_the_boundary_along_lambda_read_the_other_way() {
    use gyroscan::analyses::boundary::locate_along;
    let cpu = gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap();
    let at = Physical { lambda: -0.884, ..Physical::default() };
    let c = locate_along(
        std::slice::from_ref(&at),
        &Plan::default(),
        gyroscan::grid::Param::AD,
        (1e-4, 2e-3),
        1e-10,
        &cpu,
    )
    .unwrap()
    .remove(0);
    assert_eq!(c.kind, Some(Kind::RealPositive));
    assert!((1e-4..2e-3).contains(&c.lambda_c), "A_d_c = {}", c.lambda_c);
    let back = locate(
        &Physical { a_d: c.lambda_c, ..Physical::default() },
        &Plan::default(),
        -0.886,
        -0.882,
        1e-10,
    );
    assert!(
        (back.lambda_c + 0.884).abs() < 1e-7,
        "λ_c = {} at A_d = {}",
        back.lambda_c,
        c.lambda_c
    );
}
