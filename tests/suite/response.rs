//! `gyroscan response` and `gyroscan equilibria`: the averaged branches against the simulated
//! sweeps of the same CSV, the jumps of the hysteresis loop at the saddle-nodes, and the
//! equilibria of eq. (B2a).

use crate::common;

use std::fs;

use gyroscan::analyses::response::Averaged;
use gyroscan::physics::model::Physical;

/// One CSV row of `gyroscan response`.
struct Row {
    source: String,
    w_d: f64,
    kind: String,
    r_x: f64,
    theta_x: f64,
}

fn response(dir: &std::path::Path, grid: &str, backend: &str) -> Vec<Row> {
    fs::write(dir.join("g.toml"), grid).unwrap();
    let o = common::gyroscan(
        dir,
        &["response", "--grid", "g.toml", "--sweeps", "--backend", backend, "--out", "r.csv"],
    );
    assert!(o.status.success(), "{}", common::stderr(&o));
    let text = fs::read_to_string(dir.join("r.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header,
        [
            "source",
            "drive_frequency",
            "branch",
            "kind",
            "r_x",
            "r_y",
            "theta_x",
            "theta_y",
            "stable",
            "status"
        ]
    );
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            Row {
                source: c[0].into(),
                w_d: c[1].parse().unwrap(),
                kind: c[3].into(),
                r_x: c[4].parse().unwrap(),
                theta_x: c[6].parse().unwrap(),
            }
        })
        .collect()
}

/// A stiffening gyroscope (μ = 200 N/m³, Ω_z = 0, Table I otherwise) over w_d = 5.0e4..5.6e4.
const DUFFING: &str = "[model]\ncubic = 200.0\nOmega_z = 0.0\n\
                       [axes]\ndrive_frequency = { from = 5.0e4, to = 5.6e4, steps = 61 }\n";

/// The simulated sweeps sit on stable averaged branches: first-order averaging gives the
/// lock-in (first-harmonic) amplitude and phase to second order in the small parameter
/// ε = max(c/(m w0), |μ| r_x²/κ, |w_d²/w0² − 1|), so each swept point must agree with a stable
/// fixed point at its w_d within ε² (relative amplitude) and 2ε² (phase, rad). Measured: at
/// most 0.12 ε² and 0.65 ε². The jumps of the hysteresis loop happen at the saddle-nodes:
/// each lies inside the sweep step where its jump is seen.
fn check_sweeps_against_the_averaged_branches(rows: &[Row]) {
    let model = Physical { cubic: 200.0, omega_z: 0.0, ..Physical::default() };
    let avg = Averaged::new(&model);
    let folds: Vec<f64> = rows.iter().filter(|r| r.kind == "saddle_node").map(|r| r.w_d).collect();
    assert_eq!(folds.len(), 2, "the Duffing S-curve has two saddle-nodes: {folds:?}");
    assert!(rows.iter().filter(|r| r.source == "averaged").count() > 100);
    for source in ["sweep_up", "sweep_down"] {
        let sweep: Vec<&Row> = rows.iter().filter(|r| r.source == source).collect();
        assert_eq!(sweep.len(), 61);
        for r in &sweep {
            let eps = (model.damping / (model.mass * avg.w0))
                .max(((r.w_d / avg.w0).powi(2) - 1.0).abs())
                .max(model.cubic.abs() * r.r_x * r.r_x / model.stiffness);
            let best = avg
                .fixed_points(r.w_d)
                .into_iter()
                .filter(|p| p.stable())
                .min_by(|a, b| (a.r_x() - r.r_x).abs().total_cmp(&(b.r_x() - r.r_x).abs()))
                .expect("a stable fixed point");
            assert!(
                (best.r_x() / r.r_x - 1.0).abs() <= eps * eps,
                "{source} {}: {} vs {}",
                r.w_d,
                r.r_x,
                best.r_x()
            );
            assert!((best.theta_x() - r.theta_x).abs() <= 2.0 * eps * eps, "{source} {}", r.w_d);
        }
        // The one jump of each sweep: the largest relative change between neighbours.
        let k = (1..sweep.len())
            .max_by(|&a, &b| {
                let jump = |i: usize| (sweep[i].r_x / sweep[i - 1].r_x).ln().abs();
                jump(a).total_cmp(&jump(b))
            })
            .unwrap();
        let (lo, hi) = (sweep[k - 1].w_d.min(sweep[k].w_d), sweep[k - 1].w_d.max(sweep[k].w_d));
        assert!((sweep[k].r_x / sweep[k - 1].r_x).ln().abs() > 0.5, "{source}: no jump");
        let at = if source == "sweep_up" {
            folds.iter().cloned().fold(f64::MIN, f64::max)
        } else {
            folds.iter().cloned().fold(f64::MAX, f64::min)
        };
        assert!((lo..=hi).contains(&at), "{source} jumps in [{lo}, {hi}], saddle-node at {at}");
    }
}

#[test]
fn cpu_sweeps_follow_the_averaged_branches_and_jump_at_the_saddle_nodes() {
    let dir = tempfile::tempdir().unwrap();
    check_sweeps_against_the_averaged_branches(&response(dir.path(), DUFFING, "cpu"));
}

#[test]
fn gpu_sweeps_follow_the_averaged_branches_and_jump_at_the_saddle_nodes() {
    if common::gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    check_sweeps_against_the_averaged_branches(&response(dir.path(), DUFFING, "gpu"));
}

#[test]
fn response_refuses_grids_it_cannot_answer() {
    let cases = [
        ("[axes]\nlambda = [-0.9, -0.8]\n", "`axes.drive_frequency`"),
        ("[axes]\nlambda = [-0.9, -0.8]\ndrive_frequency = [5.1e4, 5.2e4]\n", "`axes.lambda`"),
        (
            "[model]\nmass_spread = 0.1\n[axes]\ndrive_frequency = [5.1e4, 5.2e4]\n",
            "`model.mass_spread`",
        ),
        ("[model]\ndamping = 0.0\n[axes]\ndrive_frequency = [5.1e4, 5.2e4]\n", "`model.damping`"),
        ("[axes]\nA_d = [0.0, 1e-3]\ndrive_frequency = [5.1e4, 5.2e4]\n", "`axes.A_d`"),
    ];
    for (grid, key) in cases {
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("g.toml"), grid).unwrap();
        let o = common::gyroscan(dir.path(), &["response", "--grid", "g.toml", "--out", "r.csv"]);
        assert_eq!(o.status.code(), Some(2), "{grid}");
        assert!(common::stderr(&o).contains(key), "{grid}: {}", common::stderr(&o));
        assert!(!dir.path().join("r.csv").exists());
    }
}

/// Appendix B for N = 3 through the command line: set II, x = (0, ±s, ∓s) with
/// s = sqrt(−(κ + 3λ)/μ), when κ + 3λ < 0; only the trivial solution when μ > 0, κ + 3λ > 0.
#[test]
fn equilibria_of_the_three_ring() {
    let dir = tempfile::tempdir().unwrap();
    let run = |lambda: &str| {
        let o = common::gyroscan(dir.path(), &["equilibria", "--n", "3", "--lambda", lambda]);
        assert!(o.status.success(), "{}", common::stderr(&o));
        String::from_utf8(o.stdout).unwrap()
    };
    let text = run("-1.2");
    let s = (-(2.6494 - 3.6) / 2.933f64).sqrt();
    let set_two: Vec<&str> = text
        .lines()
        .filter(|l| l.contains(",0ab,") || l.contains(",a0b,") || l.contains(",ab0,"))
        .collect();
    assert_eq!(set_two.len(), 6, "{text}");
    for l in set_two {
        let x: Vec<f64> = l.split(',').take(3).map(|v| v.parse().unwrap()).collect();
        let mut sorted = x.clone();
        sorted.sort_by(f64::total_cmp);
        assert!(
            (sorted[0] + s).abs() < 1e-9 && sorted[1] == 0.0 && (sorted[2] - s).abs() < 1e-9,
            "{l}"
        );
    }
    let text = run("-0.5");
    assert_eq!(text.lines().count(), 2, "{text}");
    assert!(text.lines().nth(1).unwrap().starts_with("0,0,0,000,0,true"), "{text}");
}

/// `gyroscan plot` on a response CSV draws the curves: the up-sweep's orange circles and the
/// black branch are there, and a CSV with a second axis is drawn at the value `--where`
/// chooses, refused without one.
#[test]
fn plot_draws_the_response_curves() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    response(d, DUFFING, "cpu");
    let o = common::gyroscan(d, &["plot", "r.csv", "--x", "drive_frequency", "--y", "r_x"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let img = image::open(d.join("r.r_x.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (960, 640));
    let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    assert!(count([213, 94, 0]) > 500, "up-sweep markers");
    assert!(count([0, 114, 178]) > 500, "down-sweep markers");
    assert!(count([0, 0, 0]) > 2000, "branches");

    fs::write(
        d.join("two.toml"),
        "[model]\ncubic = 200.0\n[axes]\nA_d = [5e-4, 1e-3]\n\
         drive_frequency = { from = 5.0e4, to = 5.3e4, steps = 31 }\n",
    )
    .unwrap();
    let o = common::gyroscan(d, &["response", "--grid", "two.toml", "--out", "two.csv"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let o = common::gyroscan(d, &["plot", "two.csv", "--x", "drive_frequency", "--y", "r_x"]);
    assert_eq!(o.status.code(), Some(2));
    let err = common::stderr(&o);
    assert!(err.contains("`A_d` takes 2 values here (0.0005, 0.001)"), "{err}");
    assert!(err.contains("--where A_d=VALUE"), "{err}");
    assert!(!d.join("two.r_x.png").exists());
    // One value of the second axis is drawn; the nearest one when it is not in the CSV.
    let args = ["plot", "two.csv", "--x", "drive_frequency", "--y", "r_x", "--where", "A_d=9e-4"];
    let o = common::gyroscan(d, &args);
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(common::stderr(&o).contains("the nearest value in the CSV is 0.001"));
    assert!(d.join("two.r_x.png").exists());
}
