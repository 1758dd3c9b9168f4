//! The bytes the redesign (issue 13) kept: reduced versions of the example grids (fewer points
//! and periods, the same kinds of run: a map with Floquet multipliers, realizations with mass
//! draws, noise with the uncoupled reference, seeded starts, a sweep, the pitchfork locus,
//! the averaged response with its sweeps, the equilibria), each run by the binary on the CPU
//! and its CSV's SHA-256 compared with the one recorded from the binary before the redesign
//! (commit 6196f10), which wrote the same bytes. A change to the numbers or to the CSV format
//! fails here: if it is meant, say so and record the new checksum.

mod common;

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
        "356de90b021db3e1a485210e8ef7fa96e0b9a02e50c6168f13a3c5388e307fd6",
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
        "133b73c87ccb4752c9f1e7f4b31cb7f9cf7103655ead3cd4333a70a06e351b17",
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
        "070fd37c107e20006f9035307a9174d2363b43795d07039fb248f6d56de6e1be",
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
        "8fbd380eaa677fff814618e1d81c71dbc1c642151d369fd648a92e0ecde708ce",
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
        "f6e80b0e9bd5cf093d99f87a0dda7d644e72cd536583cd0c1f826286ac2ad49b",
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
        let got = gyroscan::scan::file_sha256(&d.join(csv)).unwrap();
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
    let got = gyroscan::scan::file_sha256(&d.join("eq.csv")).unwrap();
    if got != "eb7babb3173377b41ea704e09625af128e48dc1d3a83a46da0702df518a5ba1d" {
        wrong.push(format!("equilibria: eq.csv has SHA-256 {got}"));
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
