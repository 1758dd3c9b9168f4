//! The real `gyroscan` binary on small grids: outputs, determinism, and bad input.

use crate::common;

use std::fs;
use std::path::Path;

use common::{bin, gyroscan, run, stderr};

/// 2 × 3 points around the critical coupling, short integration.
const SMALL: &str = r#"
[model]
n = 3
[axes]
A_d = [5.0e-4, 1.0e-3]
lambda = { from = -0.90, to = -0.86, steps = 3 }
[integration]
transient_periods = 400
measure_periods = 20
seed = 7
"#;

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    v.sort();
    v
}

#[test]
fn same_grid_and_seed_give_the_same_bytes_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("small.toml"), SMALL).unwrap();
    let mut outs = Vec::new();
    for threads in ["1", "2", "3"] {
        let out = format!("t{threads}.csv");
        let o = gyroscan(
            dir.path(),
            &["scan", "--grid", "small.toml", "--out", &out, "--backend", "cpu"]
                .into_iter()
                .chain(["--threads", threads, "--quiet"])
                .collect::<Vec<_>>(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(o.stderr.is_empty(), "--quiet printed {}", stderr(&o));
        outs.push(fs::read(dir.path().join(out)).unwrap());
    }
    assert_eq!(outs[0], outs[1]);
    assert_eq!(outs[0], outs[2]);
    let text = String::from_utf8(outs[0].clone()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 7);
    assert!(lines[0].starts_with("A_d,lambda,mean_x_1,mean_x_2,mean_x_3,amp_x_1"));
    // λ = −0.90 buckles into two equal means and one different; λ = −0.86 synchronizes.
    assert!(lines.iter().skip(1).all(|l| l.contains(",ok,")), "{text}");
    for i in [1, 4] {
        let two_alike =
            ["aab", "aba", "abb"].iter().any(|p| lines[i].contains(&format!(",split,{p},")));
        assert!(two_alike, "{}", lines[i]);
    }
    assert!(lines[3].contains(",ok,,400,true,synchronized,aaa,"), "{text}");
}

#[test]
fn scan_writes_a_heatmap_beside_the_csv_and_names_the_backend() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("small.toml"), SMALL).unwrap();
    let o = gyroscan(
        dir.path(),
        &["scan", "--grid", "small.toml", "--heatmap", "sync_error", "--backend", "cpu"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("on cpu (f64 reference integrator"), "{}", stderr(&o));
    assert_eq!(
        files_in(dir.path()),
        ["small.csv", "small.json", "small.sync_error.csv", "small.toml"]
    );
    let manifest = fs::read_to_string(dir.path().join("small.json")).unwrap();
    assert!(manifest.contains("\"kind\": \"cpu\""), "{manifest}");
    assert!(manifest.contains("\"points\": 6"), "{manifest}");
    let heat = fs::read_to_string(dir.path().join("small.sync_error.csv")).unwrap();
    let rows: Vec<Vec<&str>> = heat.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows[0], ["A_d\\lambda", "-0.9", "-0.88", "-0.86"]);
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[1][0], "0.0005");
    // λ = −0.90 is below the critical coupling (buckled), λ = −0.86 above it (synchronized).
    for row in &rows[1..] {
        assert!(row[1].parse::<f64>().unwrap() > 0.1, "{row:?}");
        assert!(row[3].parse::<f64>().unwrap() < 1e-3, "{row:?}");
    }
}

/// The newcomer's first command: the embedded default grid, a real 2048-point map.
#[test]
fn scan_without_grid_maps_the_default_example() {
    let dir = tempfile::tempdir().unwrap();
    let o = gyroscan(dir.path(), &["scan"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = fs::read_to_string(dir.path().join("adlambda.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..3], ["A_d", "lambda", "Omega_z"]);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (lam, sync) = (col("lambda"), col("sync_error"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    assert_eq!(rows.len(), 32 * 64);
    for r in &rows {
        let (l, s): (f64, f64) = (r[lam].parse().unwrap(), r[sync].parse().unwrap());
        // κ + 3λ < 0 well below −0.8835 for every A_d of the map; the boundary moves down
        // with A_d (stiffening) but stays above −0.886 up to A_d = 2e-3.
        if l < -0.8862 {
            assert!(s > 0.1, "λ = {l}: sync_error {s}");
        }
        if l > -0.8828 {
            assert!(s < 1e-3, "λ = {l}: sync_error {s}");
        }
    }
}

/// With no adapter (the Vulkan loader pointed at no driver), `auto` falls back to the CPU and
/// says so; `--backend gpu` fails with exit code 1 and writes nothing, and so does
/// `GYROSCAN_BACKEND=gpu` without the flag.
#[test]
fn without_an_adapter_auto_falls_back_to_the_cpu_and_gpu_fails() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("small.toml"), SMALL).unwrap();
    let no_gpu = |args: &[&str]| {
        run(bin()
            .current_dir(dir.path())
            .args(args)
            .env_remove("GYROSCAN_BACKEND")
            .env("WGPU_BACKEND", "vulkan")
            .env("VK_ICD_FILENAMES", "/nonexistent.json")
            .env("VK_DRIVER_FILES", "/nonexistent.json"))
    };
    let o = no_gpu(&["scan", "--grid", "small.toml", "--backend", "gpu", "--out", "g.csv"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no GPU adapter"), "{}", stderr(&o));
    assert_eq!(files_in(dir.path()), ["small.toml"]);
    let o = run(bin()
        .current_dir(dir.path())
        .args(["scan", "--grid", "small.toml", "--out", "g.csv"])
        .env("GYROSCAN_BACKEND", "gpu")
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent.json")
        .env("VK_DRIVER_FILES", "/nonexistent.json"));
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_eq!(files_in(dir.path()), ["small.toml"]);
    let o = no_gpu(&["scan", "--grid", "small.toml", "--out", "a.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("computing on the CPU"), "{}", stderr(&o));
    assert!(stderr(&o).contains("on cpu (f64"), "{}", stderr(&o));
    let cpu = gyroscan(
        dir.path(),
        &["scan", "--grid", "small.toml", "--out", "c.csv", "--backend", "cpu"],
    );
    assert!(cpu.status.success());
    assert_eq!(
        fs::read(dir.path().join("a.csv")).unwrap(),
        fs::read(dir.path().join("c.csv")).unwrap()
    );
}

/// Each bad grid file: exit code 2, one line naming the key, nothing written.
#[test]
fn bad_grid_files_exit_2_naming_the_key_and_write_nothing() {
    let cases: &[(&str, &str)] = &[
        ("[model\nn = 3\n", "TOML syntax error at line 1"),
        ("[model]\nlamda = -0.8\n", "`model.lamda` (line 2): unknown key (did you mean `lambda`?)"),
        ("[integraton]\nseed = 1\n", "`integraton` (line 1): unknown section (did you mean `integration`?)"),
        ("[axes]\nlambda = { from = -1, to = 0, steps = 0 }\n", "`axes.lambda.steps` (line 2)"),
        ("[model]\nmass = -1e-9\n", "`model.mass` (line 2): must be a finite number > 0"),
        (
            "[model]\nn = 3\nmasses = [1e-9, 1e-9]\n",
            "`model.masses` (line 3): must list one mass per gyroscope",
        ),
        (
            "[axes]\nA_d = { from = 0.0, to = 1e-3, steps = 4, scale = \"log\" }\n",
            "`axes.A_d.from` (line 2): a log axis",
        ),
        ("[model]\nn = 1\n", "`model.n` (line 2): must be an integer from 2"),
        (
            "[model]\nlambda = -0.8\n[axes]\nlambda = [-0.9, -0.8]\n",
            "`axes.lambda` (line 4): is also set in [model]",
        ),
        ("[model]\nn = 3.0\n", "`model.n` (line 2): must be an integer"),
        ("[axes]\nOmega_z = \"fast\"\n", "`axes.Omega_z` (line 2): must be"),
        ("[integration]\nsteps_per_period = 0\n", "`integration.steps_per_period` (line 2)"),
        ("[model]\ncoupling = \"sideways\"\n", "`model.coupling` (line 2)"),
        ("[axes]\nlambda = { from = -1, to = 0 }\n", "`axes.lambda.steps`: is missing"),
        ("[model]\ndamping = -1.0\n", "`model.damping` (line 2)"),
        ("[model]\nA_d = nan\n", "`model.A_d` (line 2): must be a finite number"),
        ("[axes]\nlambda = [-0.9, inf]\n", "`axes.lambda[1]` (line 2): must be a finite number"),
        ("[integration]\nmeasure_periods = 0\n", "`integration.measure_periods` (line 2)"),
        ("[integration]\ntransient_periods = -5\n", "`integration.transient_periods` (line 2)"),
        ("[integration]\ntransient = \"shot\"\n", "`integration.transient` (line 2): must be \"fixed\", \"auto\" or \"shoot\""),
        ("[model]\nmasses = \"heavy\"\n", "`model.masses` (line 2): must be an array of numbers"),
        ("[model]\nn = 100000\n", "`model.n` (line 2): must be an integer from 2 to 1024"),
        ("[integration]\nwindows = 500\n", "`integration.windows` (line 2)"),
        ("model = 3\n", "`model` (line 1): must be a table"),
        (
            "[axes]\nA_d = { from = 1e-4, to = 1e-3, steps = 2, sacle = \"log\" }\n",
            "`axes.A_d.sacle` (line 2): unknown key (did you mean `scale`?)",
        ),
        ("[model]\nnoise_D = -1e-14\n", "`model.noise_D` (line 2)"),
        ("[model]\ntau_c = 0\n", "`model.tau_c` (line 2)"),
        ("[integration]\nrealizations = 0\n", "`integration.realizations` (line 2)"),
        ("[axes]\ncoupling = [\"both\"]\n", "`axes.coupling[0]` (line 2)"),
        ("[model]\nn = 3\nn = 4\n", "TOML syntax error at line 3"),
        ("[axes]\nn = [3, 4]\n[initial]\nx = [0, 0, 0]\n", "`initial` (line 3)"),
        (
            "# fig\n[model]\nn = 3\n\n[axes.lambda]\nfrom = -1\nto = 0\nsteps = 4\nscale = \"lin\"\n",
            "`axes.lambda.scale` (line 9): must be \"linear\" or \"log\"",
        ),
        (
            "[model]\nn = 3\nmasses = [\n  1e-9,\n  1e-9,\n  0.0,\n]\n",
            "`model.masses[2]` (line 6): must be a finite number > 0",
        ),
    ];
    assert!(cases.len() >= 25);
    for (text, key) in cases {
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("bad.toml"), text).unwrap();
        let o = gyroscan(dir.path(), &["scan", "--grid", "bad.toml", "--out", "bad.csv"]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{text:?}: {err}");
        assert!(err.contains(key), "{text:?}: expected {key:?} in {err:?}");
        assert!(err.starts_with("gyroscan: error: grid file bad.toml: "), "{err:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err:?}");
        assert_eq!(files_in(dir.path()), ["bad.toml"], "{text:?}");
    }
}

#[test]
fn bad_command_lines_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("small.toml"), SMALL).unwrap();
    let huge = "[axes]\nlambda = { from = -1, to = 0, steps = 100000 }\n[integration]\ntransient_periods = 1000000\n";
    fs::write(dir.path().join("huge.toml"), huge).unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["scan", "--grid", "small.toml", "--heatmap", "nonsense"], "--heatmap nonsense"),
        (&["scan", "--grid", "small.toml", "--heatmap", "lambda"], "not an observable column"),
        (
            &["scan", "--grid", "small.toml", "--out", "small.toml"],
            "would overwrite the input small.toml",
        ),
        (&["scan", "--grid", "small.toml", "--shard", "3/3"], "0 <= i < n"),
        (
            &["scan", "--grid", "small.toml", "--shard", "1/2", "--heatmap", "sync_error"],
            "whole grid",
        ),
        (&["merge", "missing.csv", "--out", "m.csv"], "cannot read its manifest"),
        (&["scan", "--grid", "huge.toml"], "more than a day; shrink the grid or pass --force"),
        (&["scan", "--grid", "small.toml", "--out", "no/such/dir/x.csv"], "cannot write output"),
        (&["scan", "--grid", "missing.toml"], "cannot read grid file missing.toml"),
        (&["scan", "--grid", "small.toml", "--threads", "0"], "--threads"),
        (&["scan", "--grid", "small.toml", "--out", "x.json"], "JSON record goes beside the CSV"),
        (
            &["boundary", "--grid", "small.toml", "--along", "lambda", "--out", "b.json"],
            "JSON record goes beside the CSV",
        ),
        (&["equilibria", "--out", "e.json"], "JSON record goes beside the CSV"),
        (
            &["boundary", "--grid", "small.toml", "--along", "n"],
            "give a continuous model parameter",
        ),
        (&["boundary", "--grid", "small.toml", "--along", "Omega_z"], "no `Omega_z` axis"),
        (&["bench", "--periods", "2"], "--periods"),
        (&["bench", "--in-flight", "3"], "--in-flight"),
    ];
    for (args, msg) in cases {
        let o = gyroscan(dir.path(), args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(msg), "{args:?}: {}", stderr(&o));
        assert_eq!(files_in(dir.path()), ["huge.toml", "small.toml"], "{args:?}");
    }
    assert_eq!(fs::read_to_string(dir.path().join("small.toml")).unwrap(), SMALL);
}

/// A robustness scan's CSV: ring sizes and topologies by name, empty cells for the missing
/// gyroscopes of the smaller ring, `_std` columns and the uncoupled reference; the manifest
/// lists the mass draws that rebuild every realization's masses.
#[test]
fn robustness_scan_writes_statistics_and_the_mass_draws() {
    let dir = tempfile::tempdir().unwrap();
    let grid = "[model]\nmass_spread = 0.1\nOmega_z = 100\n[axes]\nn = [2, 4]\n\
                coupling = [\"bidirectional\", \"unidirectional\"]\nlambda = [-0.5]\n\
                [integration]\ntransient_periods = 50\nmeasure_periods = 8\nwindows = 4\n\
                realizations = 3\ncompare_uncoupled = true\nfloquet = false\nseed = 9\n";
    fs::write(dir.path().join("r.toml"), grid).unwrap();
    let o = gyroscan(dir.path(), &["scan", "--grid", "r.toml", "--out", "r.csv", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = fs::read_to_string(dir.path().join("r.csv")).unwrap();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    let col =
        |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("{name}"));
    assert_eq!(rows.len(), 4);
    assert_eq!(&rows[1][col("coupling")], "unidirectional");
    assert_eq!(&rows[0][col("n")], "2");
    assert_eq!(&rows[0][col("amp_y_3")], "", "N = 2 has no third gyroscope");
    assert_ne!(&rows[2][col("amp_y_4")], "");
    assert_eq!(&rows[0][col("realizations_ok")], "3");
    assert!(rows[0][col("sense_amplitude_std")].parse::<f64>().unwrap() > 0.0);
    let ratio: f64 = rows[0][col("phase_drift_ratio")].parse().unwrap();
    let drift: f64 = rows[0][col("phase_drift")].parse().unwrap();
    let uncoupled: f64 = rows[0][col("phase_drift_uncoupled")].parse().unwrap();
    assert!((ratio - drift / uncoupled).abs() < 1e-12);
    assert!(col("fraction_synchronized") < col("realizations_ok"));

    let manifest: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.path().join("r.json")).unwrap()).unwrap();
    let u = &manifest["random_draws"]["mass_u"];
    assert_eq!(u.as_array().unwrap().len(), 3);
    assert_eq!(u[0].as_array().unwrap().len(), 4);
    let g = gyroscan::grid::Grid::from_toml(grid).unwrap();
    // Realization 2 of point 2 (one start per realization: run 2 of the point).
    let r2 = gyroscan::engine::evaluate::runs_of(&g, 2).swap_remove(2).0;
    let m = 1e-9 * (1.0 + 0.1 * u[2][3].as_f64().unwrap());
    assert_eq!(r2.mass_of(3), m);
}

#[test]
fn axis_values_on_a_round_lattice_read_back_as_written() {
    let dir = tempfile::tempdir().unwrap();
    let grid = "[model]\nn = 3\n[axes]\nA_d = { from = 1.0e-4, to = 5.0e-4, steps = 5 }\n\
                lambda = { from = -0.9, to = -0.5, steps = 41 }\n\
                [integration]\ntransient_periods = 4\nmeasure_periods = 2\n";
    fs::write(dir.path().join("round.toml"), grid).unwrap();
    let o = gyroscan(
        dir.path(),
        &["scan", "--grid", "round.toml", "--out", "round.csv", "--backend", "cpu", "--quiet"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let mut r = csv::Reader::from_path(dir.path().join("round.csv")).unwrap();
    let (mut a_d, mut lambda) = (Vec::new(), Vec::new());
    for row in r.records() {
        let row = row.unwrap();
        a_d.push(row[0].to_string());
        lambda.push(row[1].to_string());
    }
    // What pandas' df[df["lambda"] == -0.68] compares: the text reads back as the literal.
    assert_eq!(lambda[22], "-0.68");
    assert_eq!(lambda[22].parse::<f64>().unwrap(), -0.68);
    assert_eq!(a_d[41], "0.0002");
    // Every value is the decimal of its lattice point, none carries round-off digits.
    for (i, v) in lambda[..41].iter().enumerate() {
        let want = (-900 + 10 * i as i64) as f64 / 1000.0;
        assert_eq!(v.parse::<f64>().unwrap(), want, "lambda[{i}] = {v}");
        assert!(v.len() <= 5, "lambda[{i}] = {v}");
    }
}
