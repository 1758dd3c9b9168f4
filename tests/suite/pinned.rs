//! The bytes the redesign (issue 13) kept: reduced versions of the example grids (fewer points
//! and periods, the same kinds of run: a map with Floquet multipliers, realizations with mass
//! draws, noise with the uncoupled reference, seeded starts, a sweep, the pitchfork locus,
//! the averaged response with its sweeps, the equilibria), each run by the binary on the CPU
//! and its CSV's SHA-256 compared with the one recorded from the binary before the redesign
//! (commit 6196f10), which wrote the same bytes. A change to the numbers or to the CSV format
//! fails here: if it is meant, say so and record the new checksum. Issue 15 added the columns
//! `transient_periods_used` and `settled` to the scans; without them the new CSVs are the
//! recorded ones byte for byte (checked when the checksums were recorded again). Issue 20 drew
//! the CPU's f64 noise from polynomials instead of the platform's `ln`, `sin`, `cos`
//! (`model::noise::normals`): the noisy grid `drift` was recorded again, its rows within
//! 5e-14 relative of the previous ones (the means, of 1e-9 size near zero, within 1.2e-12),
//! the same classes.

use crate::common;

use common::{gyroscan, stderr};

/// (grid name, grid file, command, output CSV, its SHA-256).
const RUNS: [(&str, &str, &str, &str, &str); 7] = [
    (
        "adlambda",
        r#"[model]
n = 3
Omega_z = 308.0
[axes]
A_d = { from = 1.0e-4, to = 2.0e-3, steps = 4 }
lambda = { from = -0.90, to = -0.86, steps = 8 }
[integration]
transient_periods = 300
measure_periods = 20
"#,
        "scan",
        "adlambda.csv",
        "69758ce218aa21e71774adf7b19e4d9367e078ac2be590331e091028ef1a9eba",
    ),
    (
        "fig12",
        r#"[model]
A_d = 1.0e-3
Omega_z = 100.0
mass_spread = 0.1
[axes]
n = [2, 3, 8]
lambda = [-0.7, -0.66, -0.3]
[integration]
transient_periods = 200
measure_periods = 20
realizations = 4
floquet = false
"#,
        "scan",
        "fig12.csv",
        "bf43ea5ff9ce9fc7e32e1b5e71f797d5594752d64466d6d87807c12c158a5eeb",
    ),
    (
        "drift",
        r#"[model]
A_d = 1.0e-3
Omega_z = 100.0
lambda = -0.65
mass_spread = 0.1
noise_D = 1.0e-13
tau_c = 1.0e-3
[axes]
n = [3, 5]
[integration]
transient_periods = 100
measure_periods = 40
windows = 4
realizations = 3
compare_uncoupled = true
"#,
        "scan",
        "drift.csv",
        "b6f7b901e9035fb81e086d27ef13dc37266b105fcbd04373bba7b8f00587b777",
    ),
    (
        "starts",
        r#"[axes]
A_d = [5.0e-4, 1.0e-3]
lambda = { from = -0.92, to = -0.86, steps = 4 }
[integration]
transient_periods = 200
measure_periods = 20
initial_conditions = 3
"#,
        "scan",
        "starts.csv",
        "d441bb475e47d1806aa95d9a481836e33e615204f75dae62b0a9719b29ccf2cd",
    ),
    (
        "sweep",
        r#"[model]
cubic = 200.0
lambda = 0.5
[axes]
A_d = [5.0e-4, 1.0e-3]
drive_frequency = { from = 5.0e4, to = 5.6e4, steps = 7 }
[integration]
transient_periods = 200
measure_periods = 20
sweep = "up"
"#,
        "scan",
        "sweep.csv",
        "cf2a39cafca04dac233c2a66a3dc2f77415b58492475a84cd39c9723c0f30851",
    ),
    (
        "fig7",
        r#"[model]
n = 3
Omega_z = 308.0
[axes]
A_d = { from = 1.0e-4, to = 2.0e-3, steps = 3 }
lambda = { from = -0.90, to = -0.86, steps = 41 }
[boundary]
tolerance = 1.0e-6
"#,
        "boundary",
        "fig7.boundary.csv",
        "6b5e957f1d36cc3d8695e9961a44f9c1d2193b364dc4bf59eec635e15acc14e6",
    ),
    (
        "fig15",
        r#"[model]
cubic = -200.0
Omega_z = 100.0
[axes]
drive_frequency = { from = 4.9e4, to = 5.4e4, steps = 21 }
[integration]
transient_periods = 200
measure_periods = 20
"#,
        "response",
        "fig15.response.csv",
        "d94a4ab21e300720c3e67dd6dc6c3959accfbf40c62933f8ac754d411a491a35",
    ),
];

#[test]
fn reduced_example_grids_give_the_recorded_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut wrong = Vec::new();
    for (name, grid, command, csv, sha) in RUNS {
        let file = format!("{name}.toml");
        std::fs::write(d.join(&file), grid).unwrap();
        let mut args = vec![command, "--grid", &file, "--out", csv];
        args.extend(match command {
            "boundary" => &["--along", "lambda"][..],
            "response" => &["--sweeps"][..],
            _ => &[][..],
        });
        args.extend(["--backend", "cpu", "--threads", "2", "--quiet"]);
        let o = gyroscan(d, &args);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        // Beside every CSV, its JSON record: a scan's manifest, or what the command computed
        // it from.
        let json = d.join(csv).with_extension("json");
        let record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        match command {
            "scan" => assert_eq!(record["grid"].as_str(), Some(file.as_str()), "{name}"),
            c => assert_eq!(record["command"].as_str(), Some(c), "{name}: {record}"),
        }
        let got = gyroscan::output::scan::file_sha256(&d.join(csv)).unwrap();
        if got != sha {
            wrong.push(format!("{name}: {csv} has SHA-256 {got}, recorded {sha}"));
        }
    }
    let o = gyroscan(d, &["equilibria", "--lambda", "-1.2", "--out", "eq.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("eq.json")).unwrap()).unwrap();
    assert_eq!(
        record["fixed"],
        serde_json::json!({"n": "3", "stiffness": "2.6494", "cubic": "2.933", "lambda": "-1.2"})
    );
    let got = gyroscan::output::scan::file_sha256(&d.join("eq.csv")).unwrap();
    if got != "eb7babb3173377b41ea704e09625af128e48dc1d3a83a46da0702df518a5ba1d" {
        wrong.push(format!("equilibria: eq.csv has SHA-256 {got}"));
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
