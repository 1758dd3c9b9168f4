//! The GPU in f64 (`--precision f64`, wgpu's SHADER_F64; lavapipe has it) against the f64 CPU
//! reference: the same template as f32 with `real = f64`, so the rows follow the CPU's paths
//! to round-off: amplitudes, phases, means and Floquet multipliers within 1e-9, the same
//! class and pattern at every point; noisy rings too (the f64 shaders' Box–Muller from
//! polynomials). Without an adapter these tests print why and pass,
//! unless GYROSCAN_REQUIRE_GPU=1 (CI), where they fail.

use crate::common;

use std::fs;
use std::path::Path;

use common::{gyroscan, stderr};
use gyroscan::engine::backend::gpu::{GpuBackend, Precision};

/// The f64 GPU backend, or `None` with a printed reason (a failure under GYROSCAN_REQUIRE_GPU=1).
fn gpu_f64() -> Option<GpuBackend> {
    common::gpu_in(Precision::F64)
}

fn table(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(String::from).collect();
    (header, r.records().map(|x| x.unwrap().iter().map(String::from).collect()).collect())
}

/// Every cell of `gpu` against `cpu`: text equal (class, pattern, status, floquet_kind,
/// settled), numbers within `tol` of the largest magnitude of their column (NaN for NaN).
fn assert_within(cpu: &Path, gpu: &Path, tol: f64) {
    let (header, c) = table(cpu);
    let (h2, g) = table(gpu);
    assert_eq!(header, h2);
    assert_eq!(c.len(), g.len());
    for (k, name) in header.iter().enumerate() {
        let nums: Vec<Option<(f64, f64)>> = c
            .iter()
            .zip(&g)
            .map(|(a, b)| Some((a[k].parse::<f64>().ok()?, b[k].parse::<f64>().ok()?)))
            .collect();
        if nums.iter().all(|x| x.is_none()) {
            for (i, (a, b)) in c.iter().zip(&g).enumerate() {
                assert_eq!(a[k], b[k], "row {i}, column {name}");
            }
            continue;
        }
        let scale = nums.iter().flatten().fold(0.0f64, |m, (a, _)| m.max(a.abs())).max(1e-300);
        for (i, x) in nums.iter().enumerate() {
            let (a, b) = x.unwrap_or_else(|| {
                panic!("row {i}, column {name}: `{}` against `{}`", c[i][k], g[i][k])
            });
            if a.is_nan() || b.is_nan() {
                assert!(a.is_nan() && b.is_nan(), "row {i}, column {name}: {a} against {b}");
                continue;
            }
            let d = (a - b).abs() / scale;
            // Phases wrap at ±π.
            let d = if name.contains("phase") {
                d.min(((a - b).abs() - 2.0 * std::f64::consts::PI).abs())
            } else {
                d
            };
            assert!(
                d <= tol,
                "row {i}, column {name}: {b} against the CPU's {a} ({d:e} of the column's scale)"
            );
        }
    }
}

#[test]
fn f64_scans_follow_the_cpu_within_1e_9() {
    if gpu_f64().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A map across the pitchfork with multipliers, N = 8 with adaptive transients.
    let map = "[axes]\nA_d = [5.0e-4, 1.0e-3]\nlambda = { from = -0.90, to = -0.86, steps = 9 }\n\
               [integration]\ntransient_periods = 600\nmeasure_periods = 40\n";
    let auto = "[model]\nn = 8\n[axes]\nlambda = { from = -0.9, to = -0.3, steps = 12 }\n\
                [integration]\ntransient = \"auto\"\nmax_transient_periods = 3000\nmeasure_periods = 20\n";
    // N = 24 keeps folded sums (`observables::PairSquares`): standing waves and synchronized.
    let folded = "[model]\nn = 24\n[axes]\nlambda = [-1.2, -0.5]\n\
                  [integration]\ntransient_periods = 300\nmeasure_periods = 32\n";
    // N = 100 runs one workgroup per ring (on lavapipe from N = 65), its Floquet pass too.
    let grouped = "[model]\nn = 100\n[axes]\nlambda = [-1.2, -0.5]\n\
                   [integration]\ntransient_periods = 100\nmeasure_periods = 16\n";
    for (name, grid) in [("map", map), ("auto", auto), ("folded", folded), ("grouped", grouped)] {
        fs::write(d.join(format!("{name}.toml")), grid).unwrap();
        let g = format!("{name}.toml");
        let (c, p) = (format!("{name}.cpu.csv"), format!("{name}.f64.csv"));
        let o = gyroscan(d, &["scan", "--grid", &g, "--out", &c, "--backend", "cpu", "-q"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let args = ["scan", "--grid", &g, "--out", &p, "--backend", "gpu", "--precision", "f64"];
        let o = gyroscan(d, &args);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("(f64)"), "{}", stderr(&o));
        assert_within(&d.join(&c), &d.join(&p), 1e-9);
        let m: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(d.join(&p).with_extension("json")).unwrap())
                .unwrap();
        assert_eq!(m["backend"]["precision"], "f64", "{name}");
        assert_eq!(m["backend"]["kind"], "gpu", "{name}");
    }
}

#[test]
fn validate_in_f64_holds_the_rows_to_1e_9_and_the_classes() {
    if gpu_f64().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let o = gyroscan(dir.path(), &["validate", "--precision", "f64", "--sample", "256"]);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{out}{}", stderr(&o));
    assert!(out.contains("(tolerance 1e-9)  ok"), "{out}");
    assert!(out.contains("class or pattern differs at 0 points []  ok"), "{out}");
    assert!(
        out.contains("multiplier max |Δμ|") && out.contains("(tolerance 1e-9)  ok\nvalidate"),
        "{out}"
    );
    assert!(out.contains("validate: PASS"), "{out}");
}

/// Noisy rings in f64 (the Box–Muller from polynomials, `normals_f64`) follow the f64 CPU
/// paths within 1e-9: N = 3 with mass mismatch, N = 80 one workgroup per ring.
#[test]
fn noisy_f64_scans_follow_the_cpu_within_1e_9() {
    if gpu_f64().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (n, transient, measure) in [(3, 300, 40), (80, 100, 16)] {
        let grid = format!(
            "[model]\nn = {n}\nOmega_z = 100\nmass_spread = 0.1\ntau_c = 2e-4\n\
             [axes]\nnoise_D = [0, 1e-15, 1e-13]\nlambda = [-0.65, 0.0]\n\
             [integration]\ntransient_periods = {transient}\nmeasure_periods = {measure}\n\
             windows = 4\n"
        );
        fs::write(d.join("noisy.toml"), grid).unwrap();
        let o = gyroscan(
            d,
            &["scan", "--grid", "noisy.toml", "--out", "c.csv", "--backend", "cpu", "-q"],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let args = [
            "scan",
            "--grid",
            "noisy.toml",
            "--out",
            "g.csv",
            "--backend",
            "gpu",
            "--precision",
            "f64",
            "-q",
        ];
        let o = gyroscan(d, &args);
        assert!(o.status.success(), "N = {n}: {}", stderr(&o));
        assert_within(&d.join("c.csv"), &d.join("g.csv"), 1e-9);
    }
}

/// The f64 shaders' noise: the Threefry words bit for bit, the normals those of the Rust
/// mirror `normals_f64` to 2 ulp of the radius (on lavapipe bit for bit) and within 4 ulp of
/// the CPU's `box_muller::<f64>`.
#[test]
fn f64_noise_draws_are_the_polynomial_normals() {
    use gyroscan::physics::model::noise::{box_muller, normals_f64, ring_key, threefry};
    let Some(gpu) = gpu_f64() else { return };
    let key = ring_key(12345, 678);
    let (mut exact, mut total) = (0, 0);
    for j in [0u32, 5] {
        let draws = gpu.noise_draws(key, j, 4096).unwrap();
        for (k, (words, normals)) in draws.iter().enumerate() {
            let want = threefry([k as u32, j], key);
            assert_eq!(*words, want, "draw {k} of gyroscope {j}");
            let mirror = normals_f64(want);
            let cpu = box_muller::<f64>(want);
            let ulp = mirror[0].hypot(mirror[1]) * f64::EPSILON;
            for ((a, m), c) in normals.iter().zip(mirror).zip(cpu) {
                assert!((a - m).abs() <= 2.0 * ulp, "draw {k}: {a} against the mirror's {m}");
                assert!((a - c).abs() <= 4.0 * ulp, "draw {k}: {a} against the CPU's {c}");
                exact += usize::from(a.to_bits() == m.to_bits());
                total += 1;
            }
        }
    }
    println!(
        "{exact} of {total} f64 normals equal the Rust mirror's bits on {}",
        gpu.adapter_info().name
    );
}
