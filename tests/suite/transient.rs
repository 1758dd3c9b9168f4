//! Adaptive transients (`[integration] transient = "auto"`): each point integrates as long as it
//! needs to settle, and no point that did not settle passes silently.

use crate::common;

use std::collections::HashMap;
use std::fs;
use std::path::Path;

use common::{gyroscan, stderr};

/// The rows of a CSV as maps from column to cell.
fn rows(path: &Path) -> Vec<HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| h.iter().cloned().zip(rec.unwrap().iter().map(String::from)).collect())
        .collect()
}

fn num(row: &HashMap<String, String>, col: &str) -> f64 {
    row[col].parse().unwrap_or_else(|_| panic!("{col} = {}", row[col]))
}

fn scan(d: &Path, grid: &str, args: &[&str]) -> String {
    let mut a = vec!["scan", "--grid", grid];
    a.extend(args);
    let o = gyroscan(d, &a);
    assert!(o.status.success(), "{a:?}: {}", stderr(&o));
    stderr(&o)
}

const MAP: &str = "[model]\nn = 3\nOmega_z = 308.0\n[axes]\n\
                   A_d = { from = 1.0e-4, to = 2.0e-3, steps = 32 }\n\
                   lambda = { from = -0.90, to = -0.86, steps = 64 }\n[integration]\n";

/// The example map (A_d × λ around the pitchfork, N = 3): with `transient = "auto"` every point
/// has the class of a fixed 3000-period run, fewer points are still drifting between
/// patterns (`abc`) than after the fixed 1000 periods, and the scan takes fewer ring-steps
/// than the fixed 1000-period one; the few points near λ_c that reach the cap are counted and
/// located in the warning and the manifest.
#[test]
fn the_example_map_settles_with_less_work_and_the_same_classes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("auto.toml"), format!("{MAP}transient = \"auto\"\n")).unwrap();
    fs::write(d.join("f1000.toml"), format!("{MAP}transient_periods = 1000\n")).unwrap();
    fs::write(d.join("f3000.toml"), format!("{MAP}transient_periods = 3000\n")).unwrap();
    let err = scan(d, "auto.toml", &["--backend", "cpu", "--threads", "2"]);
    scan(d, "f1000.toml", &["--backend", "cpu", "--quiet"]);
    scan(d, "f3000.toml", &["--backend", "cpu", "--quiet"]);
    let (auto, f1000, f3000) =
        (rows(&d.join("auto.csv")), rows(&d.join("f1000.csv")), rows(&d.join("f3000.csv")));
    for (a, f) in auto.iter().zip(&f3000) {
        assert_eq!(a["class"], f["class"], "A_d {} λ {}", a["A_d"], a["lambda"]);
    }
    let drifting =
        |rs: &[HashMap<String, String>]| rs.iter().filter(|r| r["pattern"] == "abc").count();
    assert!(drifting(&auto) < drifting(&f1000), "{} vs {}", drifting(&auto), drifting(&f1000));
    let json = |name: &str| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(d.join(name)).unwrap()).unwrap()
    };
    let (ma, mf) = (json("auto.json"), json("f1000.json"));
    let (sa, sf) = (ma["ring_steps"].as_f64().unwrap(), mf["ring_steps"].as_f64().unwrap());
    assert!(sa < sf / 1.2, "auto {sa:e} ring-steps, fixed {sf:e}");
    // The manifest's ring-steps are the transients the rows used.
    let used: f64 = auto.iter().map(|r| num(r, "transient_periods_used") + 100.0).sum();
    assert_eq!(sa, used * 64.0);
    let unsettled: Vec<&HashMap<String, String>> =
        auto.iter().filter(|r| r["settled"] == "false").collect();
    assert_eq!(ma["unsettled"].as_u64().unwrap() as usize, unsettled.len());
    for r in &unsettled {
        assert_eq!(num(r, "transient_periods_used"), 20_000.0);
        // Near λ_c (−0.8831 to −0.8848 over this A_d range), nowhere else.
        assert!((-0.8865..-0.882).contains(&num(r, "lambda")), "{r:?}");
    }
    if !unsettled.is_empty() {
        let warning = ma["settle_warning"].as_str().unwrap();
        assert!(warning.starts_with(&format!("{} of 2048 points had not settled", unsettled.len())));
        assert!(err.contains(warning), "{err}");
    }
    assert!(err.contains(&format!("{} unsettled", unsettled.len())), "{err}");
}

/// Next to the pitchfork (λ_c = −0.8836538 at A_d = 1e-3, Ω_z = 308): 2e-5 above it an auto
/// scan settles on the synchronized orbit, 2e-5 below on the buckled one with the offsets of a
/// fixed 20000-period run, each in fewer periods than the default fixed 1000.
#[test]
fn near_critical_points_settle_on_their_own_side() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid =
        "[model]\nA_d = 1.0e-3\nOmega_z = 308.0\n[axes]\nlambda = [-0.8836338, -0.8836738]\n\
                [integration]\n";
    fs::write(d.join("auto.toml"), format!("{grid}transient = \"auto\"\n")).unwrap();
    fs::write(d.join("long.toml"), format!("{grid}transient_periods = 20000\n")).unwrap();
    scan(d, "auto.toml", &["--backend", "cpu", "--quiet"]);
    scan(d, "long.toml", &["--backend", "cpu", "--quiet"]);
    let (auto, long) = (rows(&d.join("auto.csv")), rows(&d.join("long.csv")));
    assert_eq!((auto[0]["class"].as_str(), auto[0]["settled"].as_str()), ("synchronized", "true"));
    assert_eq!(long[0]["class"], "synchronized");
    assert_eq!((auto[1]["class"].as_str(), long[1]["class"].as_str()), ("split", "split"));
    let means = |r: &HashMap<String, String>| {
        let mut m: Vec<f64> = (1..=3).map(|j| num(r, &format!("mean_x_{j}"))).collect();
        m.sort_by(f64::total_cmp);
        m
    };
    let (a, l) = (means(&auto[1]), means(&long[1]));
    assert!(a[0] < -1e-3 && a[2] > 1e-3, "buckled: {a:?}");
    for (x, y) in a.iter().zip(&l) {
        assert!((x - y).abs() < 2e-3 * l[0].abs(), "auto {a:?}, 20000 periods {l:?}");
    }
    for r in &auto {
        assert!(num(r, "transient_periods_used") < 1000.0, "{r:?}");
    }
}

/// A unidirectional ring above its flutter threshold moves on a torus: it never settles, ends
/// at `max_transient_periods` unsettled and `unlocked`, and the scan finishes and says so.
#[test]
fn a_quasi_periodic_ring_ends_at_the_cap() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(
        d.join("q.toml"),
        "[model]\ncoupling = \"unidirectional\"\nlambda = 0.05\n[axes]\nA_d = [1.0e-3, 2.0e-3]\n\
         [integration]\ntransient = \"auto\"\nmax_transient_periods = 3000\n",
    )
    .unwrap();
    let err = scan(d, "q.toml", &["--backend", "cpu"]);
    for r in rows(&d.join("q.csv")) {
        assert_eq!(
            (r["class"].as_str(), r["settled"].as_str(), r["transient_periods_used"].as_str()),
            ("unlocked", "false", "3000")
        );
    }
    assert!(
        err.contains("2 of 2 points had not settled within max_transient_periods = 3000"),
        "{err}"
    );
}

/// The same grid and seed give the same bytes whatever the threads, the points per chunk and
/// the shards: each ring's transient is its own, however the lanes share the work.
#[test]
fn auto_scans_are_the_same_bytes_however_the_work_is_cut() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[axes]\nA_d = [5.0e-4, 1.0e-3, 2.0e-3]\nlambda = { from = -0.90, to = -0.86, steps = 30 }\n\
                [integration]\ntransient = \"auto\"\nmax_transient_periods = 2500\nmeasure_periods = 20\n";
    fs::write(d.join("g.toml"), grid).unwrap();
    let cpu = ["--backend", "cpu", "--quiet"];
    scan(d, "g.toml", &[&cpu[..], &["--out", "a.csv", "--threads", "1"]].concat());
    scan(
        d,
        "g.toml",
        &[&cpu[..], &["--out", "b.csv", "--threads", "2", "--chunk-points", "7"]].concat(),
    );
    for i in 0..2 {
        let (s, out) = (format!("{i}/2"), format!("s{i}.csv"));
        scan(d, "g.toml", &[&cpu[..], &["--shard", &s, "--out", &out]].concat());
    }
    let o = gyroscan(d, &["merge", "s0.csv", "s1.csv", "--out", "m.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = fs::read(d.join("a.csv")).unwrap();
    assert_eq!(a, fs::read(d.join("b.csv")).unwrap());
    assert_eq!(a, fs::read(d.join("m.csv")).unwrap());
    // Some rings settled early and some ran long, so the lanes did share the work unevenly.
    let used: Vec<f64> =
        rows(&d.join("a.csv")).iter().map(|r| num(r, "transient_periods_used")).collect();
    let (lo, hi) = used.iter().fold((f64::MAX, 0.0_f64), |(l, h), &u| (l.min(u), h.max(u)));
    assert!(hi >= 4.0 * lo, "{lo} to {hi}");
}

/// Bad settings of an adaptive transient are refused, naming the key and the fix.
#[test]
fn bad_adaptive_transients_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases = [
        (
            "transient = \"auto\"\ntransient_periods = 500\n",
            "integration.transient_periods",
            "min_transient_periods",
        ),
        (
            "transient = \"auto\"\nsettle_tolerance = 0.0\n",
            "integration.settle_tolerance",
            "positive",
        ),
        (
            "transient = \"auto\"\nmin_transient_periods = 300\nmax_transient_periods = 200\n",
            "integration.min_transient_periods",
            "more than max_transient_periods = 200",
        ),
        (
            "transient = \"sometimes\"\n",
            "integration.transient",
            "\"fixed\", \"auto\" or \"shoot\"",
        ),
        (
            "transient = \"shoot\"\nsettle_tolerance = 0.0\n",
            "integration.settle_tolerance",
            "positive",
        ),
        (
            "transient = \"shoot\"\nsteps_per_period = 4096\n",
            "integration.steps_per_period",
            "with transient = \"shoot\" at most",
        ),
    ];
    for (integration, key, fix) in cases {
        fs::write(
            d.join("bad.toml"),
            format!("[axes]\nlambda = [-0.9]\n[integration]\n{integration}"),
        )
        .unwrap();
        let o = gyroscan(d, &["scan", "--grid", "bad.toml", "--backend", "cpu"]);
        assert_eq!(o.status.code(), Some(2), "{integration}");
        let err = stderr(&o);
        assert!(err.contains(key) && err.contains(fix), "{integration}: {err}");
        assert!(!d.join("bad.csv").exists());
    }
    fs::write(
        d.join("noisy.toml"),
        "[model]\nnoise_D = 1e-13\n[axes]\nlambda = [-0.9]\n[integration]\ntransient = \"auto\"\n",
    )
    .unwrap();
    let o = gyroscan(d, &["scan", "--grid", "noisy.toml", "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("give transient_periods (a fixed transient) for a noisy grid"));
}

/// On the GPU (lavapipe in CI) an auto scan has the CPU's classes, its amplitudes within the
/// GPU's f32 tolerance, and mostly the same transient lengths: f32 cannot follow a residual
/// below its rounding (README, "Adaptive transients"), so a ring may stop a block or two apart.
#[test]
fn auto_on_the_gpu_agrees_with_the_cpu() {
    if common::gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[axes]\nA_d = [5.0e-4, 1.5e-3]\nlambda = { from = -0.90, to = -0.86, steps = 12 }\n\
                [integration]\ntransient = \"auto\"\nmax_transient_periods = 4000\nmeasure_periods = 20\n";
    fs::write(d.join("g.toml"), grid).unwrap();
    scan(d, "g.toml", &["--backend", "cpu", "--quiet", "--out", "cpu.csv"]);
    scan(d, "g.toml", &["--backend", "gpu", "--quiet", "--out", "gpu.csv"]);
    let (c, g) = (rows(&d.join("cpu.csv")), rows(&d.join("gpu.csv")));
    let mut apart = Vec::new();
    for (c, g) in c.iter().zip(&g) {
        assert_eq!(c["class"], g["class"], "λ {}", c["lambda"]);
        if c["class"] == "synchronized" {
            let (a, b) = (num(c, "amp_x_1"), num(g, "amp_x_1"));
            assert!((a / b - 1.0).abs() < 1e-4, "amp_x_1 {a} vs {b} at λ {}", c["lambda"]);
        }
        apart.push((num(c, "transient_periods_used") - num(g, "transient_periods_used")).abs());
    }
    apart.sort_by(f64::total_cmp);
    assert!(apart[apart.len() / 2] <= 64.0, "transients apart by {apart:?} periods");
}

/// The unsettled points are found in the rows read back once for the heatmaps too (their
/// columns first, one of them `settled`, which the search reads as well): the warning counts and
/// locates exactly the rows that say settled = false, and the `settled` heatmap shows them.
#[test]
fn the_settle_warning_locates_the_unsettled_rows_read_back_with_the_heatmaps() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[model]\nn = 3\nOmega_z = 308.0\n[axes]\n\
                lambda = { from = -0.95, to = -0.80, steps = 6 }\nA_d = [1.0e-3, 2.0e-3]\n\
                [integration]\ntransient = \"auto\"\nmax_transient_periods = 400\n\
                measure_periods = 20\n";
    fs::write(d.join("g.toml"), grid).unwrap();
    let args = ["--backend", "cpu", "--heatmap", "settled", "--heatmap", "sync_error"];
    let err = scan(d, "g.toml", &args);
    let all = rows(&d.join("g.csv"));
    let unsettled: Vec<&HashMap<String, String>> =
        all.iter().filter(|r| r["settled"] == "false").collect();
    // Below λ_c the buckled rings settle slowly: some points reach the cap, others not.
    assert!(!unsettled.is_empty() && unsettled.len() < all.len(), "{err}");
    assert!(err.contains(&format!("{} of {} points had not settled", unsettled.len(), all.len())));
    for axis in ["lambda", "A_d"] {
        let by = |a: &&&HashMap<String, String>, b: &&&HashMap<String, String>| {
            num(a, axis).total_cmp(&num(b, axis))
        };
        let (lo, hi) = (unsettled.iter().min_by(by).unwrap(), unsettled.iter().max_by(by).unwrap());
        assert!(err.contains(&format!("{axis} {} to {}", lo[axis], hi[axis])), "{axis}: {err}");
    }
    let map = fs::read_to_string(d.join("g.settled.csv")).unwrap();
    let cells = map.lines().skip(1).flat_map(|l| l.split(',').skip(1)).filter(|c| *c == "false");
    assert_eq!(cells.count(), unsettled.len(), "{map}");
}

/// A grid without axes finishes and says where its unsettled point lies without a place: the
/// one point here is the one whose monodromy matrix made nalgebra's eigenvalue iteration cycle
/// for ever and hung the scan (src/physics/eigen.rs), so it also must end (within 60 s, for the 0.01 s
/// it takes) with its multipliers in its row.
#[test]
fn a_point_without_axes_ends_with_its_multipliers_and_an_unplaced_warning() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[model]\nn = 3\nA_d = 1.0e-3\nOmega_z = 308.0\nlambda = -0.65894\n\
                [integration]\nsteps_per_period = 64\ntransient_periods = 100\n\
                measure_periods = 100\nseed = 1\n";
    fs::write(d.join("g.toml"), grid).unwrap();
    let mut child = common::bin()
        .current_dir(d)
        .args(["scan", "--grid", "g.toml"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > std::time::Duration::from_secs(60) {
            child.kill().unwrap();
            panic!("the scan of one point still runs after 60 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let row = &rows(&d.join("g.csv"))[0];
    // A stable synchronized orbit: twelve multipliers near |μ| = 0.969, the leading complex.
    assert!((num(row, "floquet_max_abs") - 0.9694).abs() < 1e-3, "{row:?}");
    assert_eq!((&*row["floquet_kind"], &*row["class"]), ("complex", "synchronized"));
    // 100 periods are too few for it to settle; the warning has no axis to place it on.
    assert_eq!(row["settled"], "false");
    assert!(err.contains("1 of 1 points had not settled by the end of the fixed transient"));
    assert!(!err.contains("lie at"), "{err}");
}
