//! Long runs that never surprise: the estimate and progress lines off a terminal, SIGINT and
//! SIGTERM at a chunk boundary, a resume that will not mix backends unless told, and a resume
//! of a finished scan that does nothing.

use crate::common;

use std::fs;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use common::{bin, gyroscan, stderr};

/// 96 rings of 16 gyroscopes, one point per chunk when asked: a few seconds of work.
const SLOW: &str = "[model]\nn = 16\n[axes]\nlambda = { from = -0.9, to = -0.3, steps = 96 }\n\
                    [integration]\ntransient_periods = 1500\nmeasure_periods = 20\nfloquet = false\n";

const SMALL: &str =
    "[axes]\nA_d = [5.0e-4, 1.0e-3]\nlambda = { from = -0.90, to = -0.86, steps = 9 }\n\
     [integration]\ntransient_periods = 300\nmeasure_periods = 20\n";

fn files_in(d: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    v.sort();
    v
}

fn rows_in(path: &Path) -> usize {
    fs::read_to_string(path).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0)
}

/// Start `scan` of slow.toml into k.csv with stderr to a file, send `signal` once `rows` rows
/// are on disk, and return its exit code and stderr.
fn interrupted(d: &Path, signal: &str, rows: usize) -> (Option<i32>, String) {
    let log = fs::File::create(d.join("log.txt")).unwrap();
    let mut child = bin()
        .current_dir(d)
        .args(["scan", "--grid", "slow.toml", "--out", "k.csv", "--backend", "cpu"])
        .args(["--chunk-points", "1", "--progress-interval", "0.2"])
        .stderr(Stdio::from(log))
        .spawn()
        .unwrap();
    common::wait_for_lines(&mut child, &d.join(".k.csv.partial"), rows + 1);
    // Progress lines come every 0.2 s; let at least one print.
    std::thread::sleep(Duration::from_millis(500));
    let k = std::process::Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let status = child.wait().unwrap();
    let text = fs::read_to_string(d.join("log.txt")).unwrap();
    fs::remove_file(d.join("log.txt")).unwrap();
    (status.code(), text)
}

#[test]
fn a_signal_stops_at_a_chunk_boundary_and_resume_gives_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("slow.toml"), SLOW).unwrap();
    let (code, log) = interrupted(d, "-INT", 3);
    assert_eq!(code, Some(130), "{log}");
    // Off a terminal: the estimate before the work, then progress lines.
    assert!(log.contains("gyroscan: estimate: "), "{log}");
    assert!(log.contains(" of 96 points (") && log.contains("ring-steps/s, ETA "), "{log}");
    assert!(log.contains("SIGINT: stopping after the chunk in flight"), "{log}");
    assert!(log.contains("stopped by SIGINT") && log.contains("--resume"), "{log}");
    assert_eq!(files_in(d), [".k.csv.partial", ".k.csv.partial.json", "slow.toml"]);
    let kept = rows_in(&d.join(".k.csv.partial"));
    assert!((3..96).contains(&kept), "stopped after {kept} rows");

    // SIGTERM too, on the resumed run: its rows are kept for the next one.
    let resume = |d: &Path| {
        let args = ["scan", "--grid", "slow.toml", "--out", "k.csv", "--backend", "cpu"];
        gyroscan(d, &args.into_iter().chain(["--resume", "--quiet"]).collect::<Vec<_>>())
    };
    let o = resume(d);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = gyroscan(
        d,
        &["scan", "--grid", "slow.toml", "--out", "whole.csv", "--backend", "cpu", "--quiet"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(fs::read(d.join("k.csv")).unwrap(), fs::read(d.join("whole.csv")).unwrap());
    for f in ["k.csv", "k.json"] {
        fs::remove_file(d.join(f)).unwrap();
    }
    let (code, log) = interrupted(d, "-TERM", 2);
    assert_eq!(code, Some(143), "{log}");
    assert!(log.contains("stopped by SIGTERM"), "{log}");
    assert_eq!(
        files_in(d),
        [".k.csv.partial", ".k.csv.partial.json", "slow.toml", "whole.csv", "whole.json"]
    );
}

/// A partial CSV whose first `rows` rows are those of `whole` and whose record says they were
/// computed on `source`.
fn fake_partial(d: &Path, whole: &str, rows: usize, source: serde_json::Value) {
    let text = fs::read_to_string(d.join(whole)).unwrap();
    let lines: Vec<&str> = text.lines().take(rows + 1).collect();
    fs::write(d.join(".x.csv.partial"), lines.join("\n") + "\n").unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join(whole).with_extension("json")).unwrap())
            .unwrap();
    let meta = serde_json::json!({
        "grid_sha256": m["grid_sha256"],
        "shard": "0/1",
        "points": [0, 18],
        "sources": [{"from_row": 0, "source": source}],
    });
    fs::write(d.join(".x.csv.partial.json"), meta.to_string()).unwrap();
}

#[test]
fn resume_on_another_backend_is_refused_unless_allowed_and_then_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), SMALL).unwrap();
    let args = ["scan", "--grid", "g.toml", "--backend", "cpu", "--quiet"];
    let o = gyroscan(d, &args.into_iter().chain(["--out", "whole.csv"]).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let gpu = serde_json::json!({"kind": "gpu", "precision": "f32", "adapter": "llvmpipe (LLVM 15.0.6, 256 bits)"});
    fake_partial(d, "whole.csv", 7, gpu);
    let resume: Vec<&str> = args.into_iter().chain(["--out", "x.csv", "--resume"]).collect();
    let o = gyroscan(d, &resume);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("7 rows computed on gpu llvmpipe (LLVM 15.0.6, 256 bits) (f32)"), "{e}");
    assert!(e.contains("this run computes on cpu (f64)") && e.contains("--allow-mixed"), "{e}");
    assert!(!d.join("x.csv").exists());
    assert_eq!(rows_in(&d.join(".x.csv.partial")), 7, "the refused resume changed the partial");

    let o = gyroscan(d, &resume.iter().copied().chain(["--allow-mixed"]).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    // These "gpu" rows were the CPU's, so the bytes are the whole scan's; the manifest says
    // which rows came from which.
    assert_eq!(fs::read(d.join("x.csv")).unwrap(), fs::read(d.join("whole.csv")).unwrap());
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("x.json")).unwrap()).unwrap();
    assert_eq!(m["mixed"][0]["rows"], serde_json::json!([0, 7]));
    assert_eq!(m["mixed"][0]["kind"], "gpu");
    assert_eq!(m["mixed"][1]["rows"], serde_json::json!([7, 18]));
    assert_eq!(m["mixed"][1]["precision"], "f64");
    let whole: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("whole.json")).unwrap()).unwrap();
    assert!(whole.get("mixed").is_none(), "{whole}");

    // The same backend resumes without a word; --allow-mixed alone is refused.
    let cpu = serde_json::json!({"kind": "cpu", "precision": "f64"});
    fake_partial(d, "whole.csv", 5, cpu);
    let o = gyroscan(
        d,
        &args.into_iter().chain(["--out", "y.csv", "--allow-mixed"]).collect::<Vec<_>>(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
}

#[test]
fn resume_of_a_finished_scan_does_nothing_unless_its_csv_changed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), SMALL).unwrap();
    let args = ["scan", "--grid", "g.toml", "--out", "k.csv", "--backend", "cpu"];
    let o = gyroscan(d, &args.into_iter().chain(["--quiet"]).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let (csv, json) = (fs::read(d.join("k.csv")).unwrap(), fs::read(d.join("k.json")).unwrap());
    let resume: Vec<&str> = args.into_iter().chain(["--resume"]).collect();
    let o = gyroscan(d, &resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("is finished (its SHA-256 matches k.json); nothing to do"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("estimate"), "it did work: {}", stderr(&o));
    // Not rewritten: the manifest keeps the first run's seconds.
    assert_eq!(fs::read(d.join("k.json")).unwrap(), json);
    // A CSV that no longer matches its manifest is computed again, to the same bytes.
    fs::write(d.join("k.csv"), &csv[..csv.len() - 10]).unwrap();
    let o = gyroscan(d, &resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("does not match the SHA-256 its manifest recorded"),
        "{}",
        stderr(&o)
    );
    assert_eq!(fs::read(d.join("k.csv")).unwrap(), csv);
}
