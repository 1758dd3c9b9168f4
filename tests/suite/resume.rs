//! Long scans that survive: chunked writing, `--resume` after `kill -9` (CSV and Parquet),
//! shards and `merge`,
//! and `--manifest` reruns, all byte for byte against one uninterrupted scan.

use crate::common;

use std::fs;
use std::process::Stdio;

use common::{bin, gyroscan, stderr};

/// 96 rings of 16 gyroscopes: a few seconds of work, one point per chunk when asked.
const SLOW: &str = "[model]\nn = 16\n[axes]\nlambda = { from = -0.9, to = -0.3, steps = 96 }\n\
                    [integration]\ntransient_periods = 1500\nmeasure_periods = 20\nfloquet = false\n";

const SMALL: &str =
    "[axes]\nA_d = [5.0e-4, 1.0e-3]\nlambda = { from = -0.90, to = -0.86, steps = 9 }\n\
                     [integration]\ntransient_periods = 300\nmeasure_periods = 20\n";

/// In CSV and in Parquet (whose scan converts its partial CSV at the end).
#[test]
fn killed_scan_resumes_to_the_same_bytes() {
    for ext in ["csv", "parquet"] {
        killed_scan_resumes_in(ext);
    }
}

fn killed_scan_resumes_in(ext: &str) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("slow.toml"), SLOW).unwrap();
    let (out, whole) = (format!("k.{ext}"), format!("whole.{ext}"));
    let args = ["scan", "--grid", "slow.toml", "--out", &out, "--backend", "cpu", "--quiet"];
    let mut child = bin()
        .current_dir(d)
        .args(args)
        .args(["--chunk-points", "1"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it (SIGKILL) once a few rows are on disk.
    let (partial, record) = (format!(".k.{ext}.partial"), format!(".k.{ext}.partial.json"));
    common::wait_for_lines(&mut child, &d.join(&partial), 4);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!d.join(&out).exists(), "a killed scan must not leave its final {ext}");
    // Nothing but the unfinished scan's own two files: no temporary output or manifest.
    let mut left: Vec<String> =
        fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    left.sort();
    assert_eq!(left, [partial.as_str(), record.as_str(), "slow.toml"]);
    let kept = fs::read_to_string(d.join(&partial)).unwrap().lines().count() - 1;
    assert!(kept < 96, "killed after {kept} rows");

    // Without --resume the unfinished scan is not overwritten.
    let o = gyroscan(d, &args);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));

    let resume = ["scan", "--grid", "slow.toml", "--out", &out, "--backend", "cpu", "--resume"];
    let o = gyroscan(d, &resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("rows kept from the unfinished run"), "{}", stderr(&o));
    assert!(!d.join(&partial).exists() && !d.join(&record).exists());
    let manifest: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("k.json")).unwrap()).unwrap();
    assert!(manifest["resumed_rows"].as_u64().unwrap() >= kept as u64);

    let o = gyroscan(
        d,
        &["scan", "--grid", "slow.toml", "--out", &whole, "--backend", "cpu", "--quiet"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(fs::read(d.join(&out)).unwrap(), fs::read(d.join(&whole)).unwrap(), "{ext}");
    // A finished scan is recognized by its checksum, and left alone.
    let o = gyroscan(d, &resume);
    assert!(stderr(&o).contains("nothing to do"), "{}", stderr(&o));
}

#[test]
fn resume_refuses_the_partial_output_of_another_grid() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("a.toml"), SMALL).unwrap();
    fs::write(d.join("b.toml"), SMALL.replace("steps = 9", "steps = 8")).unwrap();
    fs::write(d.join(".x.csv.partial"), "A_d,lambda\n").unwrap();
    fs::write(
        d.join(".x.csv.partial.json"),
        r#"{"grid_sha256": "0000", "shard": "0/1", "points": [0, 16]}"#,
    )
    .unwrap();
    let o = gyroscan(
        d,
        &["scan", "--grid", "b.toml", "--out", "x.csv", "--resume", "--backend", "cpu"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("written for another grid or shard"), "{}", stderr(&o));
    assert!(!d.join("x.csv").exists());
}

#[test]
fn merged_shards_are_the_unsharded_scan_and_bad_sets_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), SMALL).unwrap();
    let run = |args: &[&str]| {
        let o = gyroscan(d, args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    };
    run(&["scan", "--grid", "g.toml", "--out", "whole.csv", "--backend", "cpu", "--quiet"]);
    for i in 0..4 {
        let (shard, out) = (format!("{i}/4"), format!("s{i}.csv"));
        run(&[
            "scan",
            "--grid",
            "g.toml",
            "--out",
            &out,
            "--shard",
            &shard,
            "--backend",
            "cpu",
            "--quiet",
        ]);
    }
    run(&["merge", "s3.csv", "s1.csv", "s0.csv", "s2.csv", "--out", "merged.csv", "--quiet"]);
    assert_eq!(fs::read(d.join("merged.csv")).unwrap(), fs::read(d.join("whole.csv")).unwrap());

    let refused = |args: &[&str], want: &str| {
        let o = gyroscan(d, args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
        assert!(!d.join("bad.csv").exists());
    };
    refused(&["merge", "s0.csv", "s1.csv", "s3.csv", "--out", "bad.csv"], "shard 2/4 missing");
    refused(
        &["merge", "s0.csv", "s1.csv", "s1.csv", "s2.csv", "s3.csv", "--out", "bad.csv"],
        "given twice",
    );
    fs::write(
        d.join("h.toml"),
        SMALL.replace("seed", "").replace("measure_periods = 20", "measure_periods = 21"),
    )
    .unwrap();
    run(&[
        "scan",
        "--grid",
        "h.toml",
        "--out",
        "h2.csv",
        "--shard",
        "2/4",
        "--backend",
        "cpu",
        "--quiet",
    ]);
    refused(&["merge", "s0.csv", "s1.csv", "h2.csv", "s3.csv", "--out", "bad.csv"], "another grid");
    let mut t = fs::read_to_string(d.join("s1.csv")).unwrap();
    t.push_str("1,2,3\n");
    fs::write(d.join("s1.csv"), t).unwrap();
    refused(&["merge", "s0.csv", "s1.csv", "s2.csv", "s3.csv", "--out", "bad.csv"], "checksum");
}

#[test]
fn manifest_reruns_the_same_scan() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), SMALL).unwrap();
    let o =
        gyroscan(d, &["scan", "--grid", "g.toml", "--out", "a.csv", "--backend", "cpu", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("a.json")).unwrap()).unwrap();
    let toml = m["grid_toml"].as_str().unwrap();
    // Every default is written out.
    for key in ["stiffness", "noise_D", "steps_per_period", "windows", "realizations", "tolerance"]
    {
        assert!(toml.contains(key), "{key} missing from\n{toml}");
    }
    assert_eq!(
        m["csv_sha256"].as_str().unwrap(),
        gyroscan::output::scan::file_sha256(&d.join("a.csv")).unwrap()
    );
    let o = gyroscan(d, &["scan", "--manifest", "a.json", "--backend", "cpu", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(fs::read(d.join("a.csv")).unwrap(), fs::read(d.join("a.rerun.csv")).unwrap());
    let o = gyroscan(d, &["scan", "--manifest", "g.toml", "--out", "z.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not JSON"), "{}", stderr(&o));
}

/// Memory stays bounded by the chunk, not the grid: 2.5·10⁵ points (a 130 MB CSV) within a
/// 400 MB peak, where holding every row's cells at once took over 1 GB.
#[test]
fn a_large_grid_runs_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[axes]\nA_d = { from = 1e-4, to = 2e-3, steps = 500 }\n\
                lambda = { from = -0.9, to = -0.86, steps = 500 }\n\
                [integration]\nsteps_per_period = 16\ntransient_periods = 0\nmeasure_periods = 2\nfloquet = false\n";
    fs::write(d.join("big.toml"), grid).unwrap();
    let o = gyroscan(
        d,
        &["scan", "--grid", "big.toml", "--out", "big.csv", "--backend", "cpu", "--quiet"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("big.json")).unwrap()).unwrap();
    if let Some(peak) = m["peak_rss_bytes"].as_u64() {
        assert!(peak < 400 << 20, "peak resident memory {} MB", peak >> 20);
    } else {
        eprintln!("skipping the memory check: this OS does not report peak memory");
    }
    assert_eq!(fs::read_to_string(d.join("big.csv")).unwrap().lines().count(), 250_001);
}
