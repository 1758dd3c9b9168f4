//! The GPU backend (WGSL through wgpu, f32) against the Rust f32 mirror and the f64 CPU
//! reference. Without an adapter these tests print why and pass, unless GYROSCAN_REQUIRE_GPU=1
//! (set by .ci/run after installing lavapipe), where a missing adapter fails them.

use crate::common;

use gyroscan::analyses::validate::{Report, AMP_TOL, MEAN_TOL, PHASE_TOL, SYNC_THRESHOLD};
use gyroscan::engine::backend::gpu::GpuBackend;
use gyroscan::engine::evaluate::reference_point as run_point;
use gyroscan::grid::{Grid, DEFAULT_GRID};
use gyroscan::physics::classify::{classify, pattern};
use gyroscan::physics::integrate::integrate;
use gyroscan::physics::observables::{Observables, Status};
use gyroscan::physics::plan::initial_state;

use common::gpu;

/// The shader is the Rust model's mirror: same f32 arithmetic, same results to round-off, even
/// where f32 and f64 part ways (just below the critical coupling).
#[test]
fn gpu_rows_equal_the_rust_f32_mirror() {
    let Some(gpu) = gpu() else { return };
    for coupling in ["bidirectional", "unidirectional"] {
        let grid = Grid::from_toml(&format!(
            "[model]\nn = 4\ncoupling = \"{coupling}\"\n[axes]\nlambda = [-0.6, -0.6625, -0.664, -0.67, 0.02]\n\
             [integration]\ntransient_periods = 300\nmeasure_periods = 20\n"
        ))
        .unwrap();
        let rows = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..grid.len()).unwrap();
        for (i, g) in rows.iter().enumerate() {
            let m = grid.point(i).model;
            let s0 = initial_state(&m, &grid.plan, None);
            let f = integrate::<f32>(&m, &grid.plan, &s0);
            let scale = f.amp_x.iter().cloned().fold(0.0, f64::max);
            for j in 0..4 {
                for (a, b) in
                    [(g.mean_x[j], f.mean_x[j]), (g.amp_x[j], f.amp_x[j]), (g.amp_y[j], f.amp_y[j])]
                {
                    assert!((a - b).abs() < 1e-5 * scale, "{coupling} point {i}: {a} vs {b}");
                }
            }
            assert!((g.sync_error - f.sync_error).abs() < 1e-4 * f.sync_error.max(1e-3));
        }
    }
}

/// The GPU rows of `grid` against the Rust f32 mirror (`integrate::<f32>`): means and
/// amplitudes within 1e-5 of the largest mean or amplitude, the same class and pattern, every
/// point bounded; returns the GPU rows and the mirror's.
fn follow_the_f32_mirror(gpu: &GpuBackend, grid: &Grid) -> Vec<(Observables, Observables)> {
    let rows = gyroscan::engine::evaluate::single_runs(gpu, grid, 0..grid.len()).unwrap();
    rows.into_iter()
        .enumerate()
        .map(|(i, g)| {
            let m = grid.point(i).model;
            let f = integrate::<f32>(&m, &grid.plan, &initial_state(&m, &grid.plan, None));
            // Standing waves sit on means larger than their amplitudes.
            let scale = f.amp_x.iter().chain(&f.mean_x).fold(0.0f64, |a, b| a.max(b.abs()));
            for j in 0..m.n {
                for (a, b) in
                    [(g.mean_x[j], f.mean_x[j]), (g.amp_x[j], f.amp_x[j]), (g.amp_y[j], f.amp_y[j])]
                {
                    let at = format!("N = {}, point {i}, gyroscope {j}", m.n);
                    assert!((a - b).abs() < 1e-5 * scale, "{at}: {a} vs {b}");
                }
            }
            assert_eq!(g.status, Status::Ok, "N = {}, point {i}", m.n);
            assert_eq!((classify(&g), pattern(&g)), (classify(&f), pattern(&f)), "point {i}");
            (g, f)
        })
        .collect()
}

/// Past the pair-by-pair range (N = 24 keeps folded sums, see `observables::PairSquares`):
/// the shader's rows follow the Rust f32 mirror at standing-wave and synchronized points, and
/// sync_error is at the f32 floor where the ring is synchronized.
#[test]
fn folded_rings_equal_the_rust_f32_mirror() {
    let Some(gpu) = gpu() else { return };
    let n = 24;
    assert!(n > gyroscan::physics::observables::PAIRWISE_MAX);
    let grid = Grid::from_toml(&format!(
        "[model]\nn = {n}\n[axes]\nlambda = [-1.2, -0.9, -0.5, -0.3]\n\
         [integration]\ntransient_periods = 300\nmeasure_periods = 32\nfloquet = false\n"
    ))
    .unwrap();
    let mut classes = Vec::new();
    for (i, (g, f)) in follow_the_f32_mirror(&gpu, &grid).iter().enumerate() {
        if f.sync_error < SYNC_THRESHOLD {
            assert!(g.sync_error < 1e-4, "point {i}: {}", g.sync_error);
        } else {
            assert!((g.sync_error - f.sync_error).abs() < 1e-4 * f.sync_error, "point {i}");
        }
        classes.push(classify(g).name());
    }
    assert_eq!(classes, ["standing_wave", "standing_wave", "synchronized", "synchronized"]);
}

/// Rings of one workgroup each (N = 128 and 1024 here, `backend::gpu::group`): the shader's
/// rows follow the Rust f32 mirror, with the same class and pattern.
#[test]
fn grouped_rings_equal_the_rust_f32_mirror() {
    let Some(gpu) = gpu() else { return };
    for (n, lambdas, periods) in [(128, "[-1.2, -0.5]", (100, 16)), (1024, "[-0.5]", (30, 8))] {
        let grid = Grid::from_toml(&format!(
            "[model]\nn = {n}\n[axes]\nlambda = {lambdas}\n[integration]\n\
             transient_periods = {}\nmeasure_periods = {}\nfloquet = false\n",
            periods.0, periods.1
        ))
        .unwrap();
        assert_eq!(follow_the_f32_mirror(&gpu, &grid).len(), grid.len());
    }
}

/// The example map on the GPU against the f64 reference (every third point), with the
/// tolerances of README: the verdict is the same wherever λ is farther than 1e-4 from the
/// critical coupling λ_c(A_d) ≈ −(κ + 3μa²/2)/3 (a: the synchronized amplitude at that A_d).
#[test]
fn example_map_agrees_with_the_cpu_reference() {
    let Some(gpu) = gpu() else { return };
    let grid = Grid::from_toml(DEFAULT_GRID).unwrap();
    let index: Vec<usize> = (0..grid.len()).step_by(3).collect();
    let g_all = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..grid.len()).unwrap();
    let cpu: Vec<_> = index.iter().map(|&i| run_point(&grid, i)).collect();
    let g: Vec<_> = index.iter().map(|&i| g_all[i].clone()).collect();
    let r = Report::compare(&cpu, &g, &index);
    eprintln!("{}", r.render());
    assert!(r.amp <= AMP_TOL, "amp {}", r.amp);
    assert!(r.phase <= PHASE_TOL, "phase {}", r.phase);
    assert!(r.mean_rms <= MEAN_TOL, "mean {}", r.mean_rms);
    assert!(r.unsettled < index.len() / 20, "{} unsettled points", r.unsettled);
    assert!(r.statuses.is_empty());
    let p = &grid.base;
    let lambda_axis = 1;
    let steps = grid.axes[lambda_axis].steps;
    let mut checked = 0;
    for &i in &r.verdicts {
        let row = i / steps;
        // λ = −0.86 (last column) is synchronized for every A_d of the map.
        let a = g_all[row * steps + steps - 1].amp_x[0];
        assert!(g_all[row * steps + steps - 1].sync_error < SYNC_THRESHOLD);
        let lambda_c = -(p.stiffness + 1.5 * p.cubic * a * a) / 3.0;
        let lambda = grid.point(i).model.lambda;
        assert!(
            (lambda - lambda_c).abs() <= 1e-4,
            "verdicts differ at λ = {lambda}, λ_c = {lambda_c}"
        );
        checked += 1;
    }
    eprintln!("{checked} verdict differences, all within 1e-4 of λ_c");
    // The class and pattern agree wherever the point settled on both backends and lies
    // farther than 1e-4 from λ_c.
    let mut compared = 0;
    for (k, &i) in index.iter().enumerate() {
        let (c, g) = (&cpu[k], &g_all[i]);
        let row = i / steps;
        let a = g_all[row * steps + steps - 1].amp_x[0];
        let lambda_c = -(p.stiffness + 1.5 * p.cubic * a * a) / 3.0;
        let far = (grid.point(i).model.lambda - lambda_c).abs() > 1e-4;
        if far && c.settle.max(g.settle) < MEAN_TOL {
            assert_eq!(classify(c), classify(g), "point {i}");
            assert_eq!(pattern(c), pattern(g), "point {i}");
            compared += 1;
        }
    }
    assert!(compared > index.len() * 9 / 10, "only {compared} points compared");
}

/// Figs. 5/6 on the GPU: the same verdicts and synchronized state as the f64 reference.
#[test]
fn figs_5_and_6_on_the_gpu() {
    let Some(gpu) = gpu() else { return };
    let grid = Grid::from_toml("[axes]\nlambda = [-0.884, -0.883]\n").unwrap();
    let rows = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..2).unwrap();
    assert!(rows[0].sync_error > 0.1, "λ = −0.884: {}", rows[0].sync_error);
    assert!(rows[1].sync_error < SYNC_THRESHOLD, "λ = −0.883: {}", rows[1].sync_error);
    let c = run_point(&grid, 1);
    for j in 0..3 {
        assert!((rows[1].amp_x[j] / c.amp_x[j] - 1.0).abs() < AMP_TOL);
        assert!((rows[1].phase_y[j] - c.phase_y[j]).abs() < PHASE_TOL);
        assert!(rows[1].mean_x[j].abs() < MEAN_TOL * c.amp_x[j]);
    }
}

/// A runaway point is frozen and flagged on the GPU; its neighbours in the batch are untouched.
#[test]
fn diverging_point_does_not_spoil_the_batch() {
    let Some(gpu) = gpu() else { return };
    let grid = Grid::from_toml(
        "[model]\ncubic = -2000.0\nlambda = 0.5\n[axes]\nA_d = [1e-4, 2e-2, 2e-4]\n\
         [integration]\ntransient_periods = 200\nmeasure_periods = 20\n",
    )
    .unwrap();
    let rows = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..3).unwrap();
    assert_eq!(
        rows.iter().map(|o| o.status).collect::<Vec<_>>(),
        [Status::Ok, Status::Diverged, Status::Ok]
    );
    for i in [0, 2] {
        let c = run_point(&grid, i);
        assert!((rows[i].amp_x[0] / c.amp_x[0] - 1.0).abs() < AMP_TOL);
    }
}

/// Batches: a grid split over several submissions gives the rows of one submission.
#[test]
fn ranges_give_the_same_rows_as_one_run() {
    let Some(gpu) = gpu() else { return };
    let grid = Grid::from_toml(
        "[axes]\nlambda = { from = -0.9, to = -0.8, steps = 7 }\n[integration]\ntransient_periods = 100\nmeasure_periods = 10\n",
    )
    .unwrap();
    let whole = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..7).unwrap();
    let mut parts = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..3).unwrap();
    parts.extend(gyroscan::engine::evaluate::single_runs(&gpu, &grid, 3..7).unwrap());
    assert_eq!(whole, parts);
}

#[test]
fn unknown_adapter_name_is_an_input_error_listing_the_adapters() {
    let Some(gpu) = gpu() else { return };
    let err =
        GpuBackend::new(Some("no-such-gpu-anywhere")).err().expect("no adapter has that name");
    assert_eq!(err.exit_code(), 2);
    let msg = err.to_string();
    assert!(msg.contains("`no-such-gpu-anywhere`"), "{msg}");
    assert!(msg.contains(&gpu.adapter_info().name), "{msg}");
    // The command line names the flag that chose it.
    let dir = tempfile::tempdir().unwrap();
    let o = common::gyroscan(
        dir.path(),
        &["scan", "--backend", "gpu", "--adapter", "no-such-gpu-anywhere", "--out", "x.csv"],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = common::stderr(&o);
    assert!(err.contains("--adapter no-such-gpu-anywhere: no adapter's name contains it"), "{err}");
    assert!(err.contains(&gpu.adapter_info().name), "{err}");
}

/// The binary on the GPU: `--backend gpu` computes there and records the adapter in the
/// manifest, with an estimate measured there.
#[test]
fn scan_records_the_adapter() {
    let Some(gpu) = gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("g.toml"),
        "[axes]\nlambda = [-0.9, -0.86]\n[integration]\ntransient_periods = 300\nmeasure_periods = 10\n",
    )
    .unwrap();
    let run = |args: &[&str]| common::gyroscan(dir.path(), args);
    let o = run(&["scan", "--grid", "g.toml", "--backend", "gpu", "--out", "gpu.csv"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let name = &gpu.adapter_info().name;
    assert!(err.contains(&format!("on gpu {name}")), "{err}");
    // The estimate on a GPU comes from a short run there, not from a table.
    assert!(err.contains("gyroscan: estimate: ") && err.contains("(at a measured "), "{err}");
    let manifest = std::fs::read_to_string(dir.path().join("gpu.json")).unwrap();
    assert!(
        manifest.contains("\"kind\": \"gpu\"") && manifest.contains(name.as_str()),
        "{manifest}"
    );
    let rows = std::fs::read_to_string(dir.path().join("gpu.csv")).unwrap();
    let header: Vec<&str> = rows.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "sync_error").unwrap();
    let sync: Vec<f64> =
        rows.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect();
    assert!(sync[0] > 0.1 && sync[1] < SYNC_THRESHOLD, "{sync:?}");
}

/// `--backend auto` chooses from rates measured on both backends and cached per device: an
/// empty cache is measured (a GPU and a CPU rate for the grid's N written), and the faster
/// one computes; a cache that says the GPU is faster makes auto take it, one that says the
/// CPU is, the CPU, neither measuring again; a rate kept under another driver's key does not
/// count (measured anew beside it); a named adapter is taken without measuring.
#[test]
fn auto_chooses_from_rates_measured_and_cached_per_device() {
    let Some(gpu) = gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("g.toml"),
        "[axes]\nlambda = [-0.9, -0.86]\n[integration]\ntransient_periods = 100\nmeasure_periods = 10\n",
    )
    .unwrap();
    let cache = d.join("cache").join("rates.json");
    let auto = |extra: &[&str]| {
        let mut cmd = common::bin();
        cmd.current_dir(d)
            .env_remove("GYROSCAN_BACKEND")
            .env("GYROSCAN_CACHE_DIR", d.join("cache"));
        let o = common::run(cmd.args(["scan", "--grid", "g.toml", "--out", "a.csv"]).args(extra));
        let err = common::stderr(&o);
        assert!(o.status.success(), "{err}");
        let manifest: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("a.json")).unwrap()).unwrap();
        (err, manifest["backend"]["kind"].as_str().unwrap().to_string())
    };
    let rates = || -> serde_json::Map<String, serde_json::Value> {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&cache).unwrap()).unwrap();
        v["ring_steps_per_second"].as_object().unwrap().clone()
    };
    let write = |r: &serde_json::Map<String, serde_json::Value>| {
        let v = serde_json::json!({ "ring_steps_per_second": r });
        std::fs::write(&cache, v.to_string()).unwrap();
    };
    let name = &gpu.adapter_info().name;

    let (err, kind) = auto(&[]);
    assert!(err.contains("gyroscan: auto: ") && err.contains("measured now, cached in"), "{err}");
    let measured = rates();
    assert_eq!(measured.len(), 2, "{measured:?}");
    let gpu_key = measured.keys().find(|k| k.starts_with(&format!("gpu {name} |"))).unwrap();
    let cpu_key = measured.keys().find(|k| k.starts_with("cpu ")).unwrap();
    assert!(gpu_key.contains("| N = 3 |") && cpu_key.contains("| N = 3 |"), "{measured:?}");
    let faster =
        if measured[gpu_key].as_f64() > measured[cpu_key].as_f64() { "gpu" } else { "cpu" };
    assert_eq!(kind, faster, "{err}");

    for (g, c, want) in [(1e12, 1.0, "gpu"), (1.0, 1e12, "cpu")] {
        let mut r = measured.clone();
        r.insert(gpu_key.clone(), g.into());
        r.insert(cpu_key.clone(), c.into());
        write(&r);
        let (err, kind) = auto(&[]);
        assert_eq!(kind, want, "{err}");
        assert!(err.contains("measured before") && err.contains("1.00e12"), "{err}");
        assert!(err.contains(&format!("computing on {want}")), "{err}");
    }

    // The GPU rate under another driver's name: measured again for this one.
    let mut r = measured.clone();
    let other = gpu_key.replace(&gpu.adapter_info().driver_info, "another driver");
    assert_ne!(&other, gpu_key);
    r.insert(other.clone(), r[gpu_key].clone());
    r.remove(gpu_key);
    write(&r);
    let (err, _) = auto(&[]);
    assert!(err.contains("measured now"), "{err}");
    let now = rates();
    assert!(now.contains_key(&other) && now.contains_key(gpu_key) && now.len() == 3, "{now:?}");

    // A named adapter: no measuring, no note.
    std::fs::remove_file(&cache).unwrap();
    let (err, kind) = auto(&["--adapter", name]);
    assert_eq!(kind, "gpu");
    assert!(!err.contains("auto:") && !cache.exists(), "{err}");
}

/// The variational pass on the GPU (one invocation per column, f32) reproduces the f64
/// monodromy matrix of the CPU, and through it the leading multipliers of a map.
#[test]
fn gpu_monodromy_matches_the_cpu() {
    use gyroscan::physics::floquet::monodromy;
    let Some(gpu) = gpu() else { return };
    let grid = Grid::from_toml(
        "[axes]\nlambda = [-0.89, -0.8835, -0.5]\n[integration]\ntransient_periods = 600\nmeasure_periods = 10\n",
    )
    .unwrap();
    let rows = gyroscan::engine::evaluate::points(
        &gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap(),
        &grid,
        0..3,
    )
    .unwrap();
    let states: Vec<&[f64]> = rows.iter().map(|o| &o.final_state[..]).collect();
    let models: Vec<_> = (0..3).map(|i| grid.point(i).model).collect();
    let m = gpu.monodromies(&models, &grid.plan, &states).unwrap();
    for i in 0..3 {
        let c = monodromy(&grid.point(i).model, &grid.plan, &rows[i].final_state);
        let scale = c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (k, v) in c.iter().enumerate() {
            assert!(
                (m[i][k] as f64 - v).abs() < 1e-4 * scale,
                "point {i} entry {k}: {} vs {v}",
                m[i][k]
            );
        }
    }
    let grid = Grid::from_toml(DEFAULT_GRID).unwrap();
    let (gr, cr) = (
        gyroscan::engine::evaluate::points(&gpu, &grid, 0..grid.len()).unwrap(),
        gyroscan::engine::evaluate::points(
            &gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap(),
            &grid,
            0..grid.len(),
        )
        .unwrap(),
    );
    let mut same_kind = 0;
    for (a, b) in gr.iter().zip(&cr) {
        let (fa, fb) = (a.floquet.unwrap(), b.floquet.unwrap());
        assert!((fa.max_abs - fb.max_abs).abs() < 1e-3, "{} vs {}", fa.max_abs, fb.max_abs);
        same_kind += usize::from(fa.kind == fb.kind);
    }
    assert!(same_kind * 100 >= gr.len() * 99, "{same_kind} of {} kinds agree", gr.len());
}

/// `gyroscan boundary` with the multipliers from the GPU: the same locus as the CPU (f64) to
/// within the bisection tolerance, the same (real, positive) crossing multiplier.
#[test]
fn boundary_on_the_gpu_matches_the_cpu() {
    use gyroscan::analyses::boundary::locus;
    use gyroscan::engine::backend::cpu::CpuBackend;
    let Some(gpu) = gpu() else { return };
    let grid = Grid::from_toml(
        "[axes]\nA_d = [1e-4, 1e-3, 2e-3]\nlambda = [-0.90, -0.86]\n[boundary]\ntolerance = 1e-7\n",
    )
    .unwrap();
    let (_, c) = locus(&grid, &CpuBackend::new(2).unwrap()).unwrap();
    let (_, g) = locus(&grid, &gpu).unwrap();
    for (a, b) in c.iter().zip(&g) {
        assert!((a.lambda_c - b.lambda_c).abs() < 3e-7, "{} vs {}", a.lambda_c, b.lambda_c);
        assert_eq!(a.kind, b.kind);
    }
}

/// Per-gyroscope masses, drawn with `mass_spread` or listed in `masses`, reach the shader: GPU
/// rows within the README tolerances of the CPU reference.
#[test]
fn mismatched_masses_agree_with_the_cpu() {
    let Some(gpu) = gpu() else { return };
    // Above λ_c(5) ≈ −0.73 the ring has one attractor; below it buckles into one of several
    // static patterns, and f32 round-off may pick another one than f64 (README, "GPU
    // tolerances"): the explicit masses below land on two different ones at λ = −0.9.
    for (masses, lambdas) in [
        ("mass_spread = 0.1", "[-0.9, -0.5, 0.0, 0.5]"),
        ("masses = [0.93e-9, 1.0e-9, 1.08e-9, 0.97e-9, 1.02e-9]", "[-0.6, -0.5, 0.0, 0.5]"),
    ] {
        let grid =
            Grid::from_toml(&format!("[model]\nn = 5\n{masses}\n[axes]\nlambda = {lambdas}\n"))
                .unwrap();
        let g = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..4).unwrap();
        let c: Vec<_> = (0..4).map(|i| run_point(&grid, i)).collect();
        let r = Report::compare(&c, &g, &[0, 1, 2, 3]);
        assert!(r.passed(), "{masses}: {}", r.render());
    }
}

/// The WGSL generator draws the CPU's stream: the same Threefry words bit for bit, and normals
/// equal to the Rust f32 Box–Muller within f32 round-off of log, sin and cos.
#[test]
fn gpu_noise_stream_is_the_cpu_stream() {
    use gyroscan::physics::model::noise::{box_muller, ring_key, threefry};
    let Some(gpu) = gpu() else { return };
    let key = ring_key(12345, 678);
    for j in [0u32, 5] {
        let draws = gpu.noise_draws(key, j, 4096).unwrap();
        for (k, (words, normals)) in draws.iter().enumerate() {
            let want = threefry([k as u32, j], key);
            assert_eq!(*words, want, "draw {k} of gyroscope {j}");
            let z = box_muller::<f32>(want).map(f64::from);
            for (a, b) in normals.iter().zip(z) {
                assert!((a - b).abs() < 1e-5 * (1.0 + b.abs()), "draw {k}: {a} vs {b}");
            }
        }
    }
}

/// A noisy, mass-mismatched ring on the GPU against the Rust f32 mirror (same stream, so the
/// same path to round-off) and the f64 reference (within the GPU tolerances).
#[test]
fn noisy_rings_on_the_gpu_follow_the_cpu_paths() {
    let Some(gpu) = gpu() else { return };
    // N = 80 runs one workgroup per ring (`backend::gpu::group`), with the same noise blocks.
    for (n, transient, measure) in [(3, 300, 40), (80, 100, 16)] {
        let grid = Grid::from_toml(&format!(
            "[model]\nn = {n}\nOmega_z = 100\nmass_spread = 0.1\ntau_c = 2e-4\n\
             [axes]\nnoise_D = [0, 1e-15, 1e-13]\nlambda = [-0.65, 0.0]\n\
             [integration]\ntransient_periods = {transient}\nmeasure_periods = {measure}\n\
             windows = 4\nfloquet = false\n"
        ))
        .unwrap();
        let rows = gyroscan::engine::evaluate::single_runs(&gpu, &grid, 0..grid.len()).unwrap();
        for (i, g) in rows.iter().enumerate() {
            let m = grid.point(i).model;
            let s0 = initial_state(&m, &grid.plan, None);
            let f = integrate::<f32>(&m, &grid.plan, &s0);
            let c = run_point(&grid, i);
            let scale = f.amp_y.iter().cloned().fold(0.0, f64::max);
            for j in 0..n {
                assert!(
                    (g.amp_y[j] - f.amp_y[j]).abs() < 1e-4 * scale,
                    "N = {n}, point {i}: mirror"
                );
                assert!((g.amp_y[j] / c.amp_y[j] - 1.0).abs() < AMP_TOL, "N = {n}, point {i}: f64");
                assert!(
                    (g.phase_y[j] - c.phase_y[j]).abs() < PHASE_TOL,
                    "N = {n}, point {i}: phase"
                );
            }
            assert!((g.sense_phase - c.sense_phase).abs() < PHASE_TOL, "N = {n}, point {i}");
        }
        // The noise does move the sense output: the strongest noise changes the phase drift.
        assert!((rows[4].phase_drift - rows[0].phase_drift).abs() > 1e-6, "N = {n}: {rows:?}");
    }
}

/// On the GPU too, the zero-noise points of a noisy grid are the deterministic rows exactly
/// (they run the noiseless shader), and realizations batch with the other points.
#[test]
fn zero_noise_rows_on_the_gpu_equal_the_deterministic_scan() {
    let Some(gpu) = gpu() else { return };
    let short = "[integration]\ntransient_periods = 200\nmeasure_periods = 20\nfloquet = false\n";
    let noisy =
        Grid::from_toml(&format!("[axes]\nnoise_D = [0, 1e-14]\nlambda = [-0.9, -0.7]\n{short}"))
            .unwrap();
    let plain = Grid::from_toml(&format!("[axes]\nlambda = [-0.9, -0.7]\n{short}")).unwrap();
    let (a, b) = (
        gyroscan::engine::evaluate::points(&gpu, &noisy, 0..4).unwrap(),
        gyroscan::engine::evaluate::points(&gpu, &plain, 0..2).unwrap(),
    );
    assert_eq!(a[0], b[0]);
    assert_eq!(a[1], b[1]);
    assert_ne!(a[2].amp_y, b[0].amp_y);
    let many = Grid::from_toml(&format!(
        "[model]\nmass_spread = 0.1\n[axes]\nlambda = [-0.9, -0.7]\n{short}realizations = 3\n"
    ))
    .unwrap();
    let rows = gyroscan::engine::evaluate::points(&gpu, &many, 0..2).unwrap();
    let cpu = gyroscan::engine::evaluate::points(
        &gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap(),
        &many,
        0..2,
    )
    .unwrap();
    for (g, c) in rows.iter().zip(&cpu) {
        let (ge, ce) = (g.ensemble.as_ref().unwrap(), c.ensemble.as_ref().unwrap());
        assert_eq!((ge.ok, ge.total), (3, 3));
        let k = gyroscan::physics::observables::Observables::numeric_names(3)
            .iter()
            .position(|c| c == "sense_amplitude")
            .unwrap();
        assert!((ge.mean[k] / ce.mean[k] - 1.0).abs() < AMP_TOL, "{} {}", ge.mean[k], ce.mean[k]);
    }
}

/// A failing device (a buffer map that fails, injected): a single failure is retried and
/// changes nothing; a lasting one keeps the finished chunks, retries once, and finishes on the
/// CPU with the warnings in the manifest. An out-of-memory-like error and a lost device (the
/// adapter is opened again) cost a retry, not results.
#[test]
fn device_faults_cost_time_not_results() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("g.toml"),
        "[axes]\nlambda = { from = -0.9, to = -0.86, steps = 6 }\n\
         [integration]\ntransient_periods = 200\nmeasure_periods = 20\nfloquet = false\n",
    )
    .unwrap();
    let scan = |out: &str, backend: &str, fault: Option<&str>| {
        let mut c = common::bin();
        c.current_dir(d).args(["scan", "--grid", "g.toml", "--out", out, "--backend", backend]);
        c.args(["--chunk-points", "2"]);
        if let Some(f) = fault {
            c.env("GYROSCAN_INJECT_GPU_FAULT", f);
        }
        let o = common::run(&mut c);
        let err = common::stderr(&o);
        assert!(o.status.success(), "{err}");
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join(out).with_extension("json")).unwrap(),
        )
        .unwrap();
        let csv = std::fs::read_to_string(d.join(out)).unwrap();
        (csv, m["warnings"].as_array().unwrap().clone(), err)
    };
    let (gpu_csv, none, _) = scan("gpu.csv", "gpu", None);
    assert!(none.is_empty());
    let (cpu_csv, _, _) = scan("cpu.csv", "cpu", None);

    // Read-back 1 (the state of the first chunk) fails once: retried, the same bytes.
    let (csv, warnings, err) = scan("once.csv", "gpu", Some("once:1"));
    assert_eq!(csv, gpu_csv);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(err.contains("retrying this chunk on the GPU"), "{err}");

    // From read-back 2 on every map fails: chunk 0 (points 0, 1) stays the GPU's, the rest is
    // the CPU's.
    let (csv, warnings, err) = scan("after.csv", "gpu", Some("after:2"));
    assert!(err.contains("the rest of the scan runs on the CPU"), "{err}");
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    let (rows, g, c): (Vec<&str>, Vec<&str>, Vec<&str>) =
        (csv.lines().collect(), gpu_csv.lines().collect(), cpu_csv.lines().collect());
    assert_eq!(rows.len(), 7);
    assert_eq!(rows[..3], g[..3]);
    assert_eq!(rows[3..], c[3..]);

    // Before read-back 2 (the sums of the second chunk) the device is asked for a buffer it
    // cannot hold: the error takes the uncaptured path of an out-of-memory error; retried, the
    // same bytes.
    let (csv, warnings, err) = scan("oom.csv", "gpu", Some("oom:2"));
    assert_eq!(csv, gpu_csv);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].as_str().unwrap().contains("device error"), "{warnings:?}");
    assert!(err.contains("retrying this chunk on the GPU"), "{err}");

    // The device is destroyed before read-back 2: the adapter is opened again and the chunk
    // retried on the new device, the same bytes.
    let (csv, warnings, err) = scan("lost.csv", "gpu", Some("lost:2"));
    assert_eq!(csv, gpu_csv);
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(warnings[0].as_str().unwrap().contains("device lost"), "{warnings:?}");
    assert!(warnings[1].as_str().unwrap().contains("opened"), "{warnings:?}");
    assert!(!err.contains("the rest of the scan runs on the CPU"), "{err}");
}

/// `gyroscan boundary` on a failing device gets scan's retry and CPU fallback, and a device
/// failure is never reported as a bad grid: one failed read-back is retried (the GPU's bytes);
/// a device that fails from the start finishes on the CPU, with the CPU's bytes and a warning.
#[test]
fn boundary_retries_a_failing_device_and_falls_back_to_the_cpu() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("b.toml"),
        "[axes]\nA_d = [1e-4, 1e-3]\nlambda = [-0.90, -0.86]\n[boundary]\ntolerance = 1e-5\n",
    )
    .unwrap();
    let boundary = |out: &str, backend: &str, fault: Option<&str>| {
        let mut c = common::bin();
        c.current_dir(d).args(["boundary", "--grid", "b.toml", "--along", "lambda"]);
        c.args(["--out", out, "--backend", backend]);
        if let Some(f) = fault {
            c.env("GYROSCAN_INJECT_GPU_FAULT", f);
        }
        let o = common::run(&mut c);
        let err = common::stderr(&o);
        assert_eq!(o.status.code(), Some(0), "{backend} {fault:?}: {err}");
        (std::fs::read_to_string(d.join(out)).unwrap(), err)
    };
    let (gpu_csv, err) = boundary("gpu.csv", "gpu", None);
    assert!(!err.contains("warning"), "{err}");
    let (cpu_csv, _) = boundary("cpu.csv", "cpu", None);

    let (csv, err) = boundary("once.csv", "gpu", Some("once:0"));
    assert_eq!(csv, gpu_csv);
    assert!(err.contains("retrying this chunk on the GPU"), "{err}");

    let (csv, err) = boundary("after.csv", "gpu", Some("after:0"));
    assert_eq!(csv, cpu_csv);
    assert!(err.contains("the rest of the scan runs on the CPU"), "{err}");
}

/// A sweep says on stderr the device that computes it: the GPU when it runs on the GPU (it
/// used to name the CPU reference whatever the backend).
#[test]
fn a_sweep_names_the_device_it_runs_on() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("s.toml"),
        "[axes]\nlambda = [-0.9, -0.88]\n[integration]\ntransient_periods = 50\n\
         measure_periods = 4\nsweep = \"up\"\n",
    )
    .unwrap();
    let o = common::gyroscan(d, &["scan", "--grid", "s.toml", "--backend", "gpu"]);
    let err = common::stderr(&o);
    assert!(o.status.success(), "{err}");
    let line = err.lines().find(|l| l.contains("ring-steps, on")).expect("the start line");
    assert!(line.contains("on gpu ") && line.contains("sweep up along the last axis"), "{line}");
    assert!(!line.contains("cpu"), "{line}");
    let o =
        common::gyroscan(d, &["scan", "--grid", "s.toml", "--out", "c.csv", "--backend", "cpu"]);
    let err = common::stderr(&o);
    assert!(err.contains("on cpu (f64 reference integrator"), "{err}");
}

/// `bench --json` separates the compute passes (timestamp queries) from the rest where the
/// adapter measures them (lavapipe does): 0 < kernel ≤ wall; and says the batches in flight.
#[test]
fn bench_json_times_the_compute_passes() {
    let Some(gpu) = gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let o = common::gyroscan(
        dir.path(),
        &[
            "bench",
            "--no-cpu",
            "--rings",
            "256",
            "--periods",
            "10",
            "--n",
            "3",
            "--json",
            "--in-flight",
            "1",
        ],
    );
    assert!(o.status.success(), "{}", common::stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let run = &doc["runs"][0];
    assert_eq!(run["n"], 3);
    assert_eq!(run["device"]["kind"], "gpu");
    assert_eq!(run["gpu_batches_in_flight"], 1);
    let seconds = run["seconds"].as_f64().unwrap();
    let measures = gpu.adapter_info().name.contains("llvmpipe");
    match run["kernel_seconds"].as_f64() {
        Some(k) => {
            assert!(k > 0.0 && k <= seconds, "{run}");
            let other = run["other_seconds"].as_f64().unwrap();
            assert!((k + other - seconds).abs() < 1e-9, "{run}");
        }
        None => assert!(!measures, "lavapipe has TIMESTAMP_QUERY, yet no kernel time: {run}"),
    }
}

/// Steering the rings per batch to a dispatch duration (`backend::gpu::pace`, on by default on
/// hardware GPUs) changes how many batches a run takes, never its rows: with a 100 µs target
/// (so every batch is shrunk to the fewest rings), 2048 rings of a fixed-transient map and of
/// an adaptive-transient one take more batches than with none, and give the same rows bit
/// for bit.
#[test]
fn steered_batches_give_the_same_rows() {
    let Some(gpu) = gpu() else { return };
    let grid = |transient: &str| {
        Grid::from_toml(&format!(
            "[axes]\nlambda = {{ from = -1.2, to = 0.2, steps = 2048 }}\n\
             [integration]\n{transient}\nmeasure_periods = 8\nfloquet = false\n"
        ))
        .unwrap()
    };
    for g in [
        grid("transient_periods = 40"),
        grid("transient = \"auto\"\nmin_transient_periods = 32\nmax_transient_periods = 256"),
    ] {
        let run = || {
            let (before, overlapped) = (gpu.read_backs(), gpu.overlapped_batches());
            let rows = gyroscan::engine::evaluate::single_runs(&gpu, &g, 0..g.len()).unwrap();
            (format!("{rows:?}"), gpu.read_backs() - before, gpu.overlapped_batches() - overlapped)
        };
        gpu.set_dispatch_target(None);
        let (whole, few, _) = run();
        gpu.set_dispatch_target(Some(std::time::Duration::from_micros(100)));
        run(); // learns that its batches are too slow for the target
        let (steered, many, overlapped) = run();
        gpu.set_batches_in_flight(1);
        let (serial, _, none) = run();
        gpu.set_batches_in_flight(2);
        gpu.set_dispatch_target(None);
        assert_eq!(none, 0, "one batch in flight, yet {none} submitted beside another");
        assert!(serial == whole, "batches in turn changed the rows");
        println!("{many} read-backs steered, {few} without; {overlapped} batches overlapped");
        assert!(many > few, "{many} read-backs steered, {few} without");
        assert!(steered == whole, "steered batches changed the rows");
        // Fixed transients run batch after batch with the next one submitted before the
        // current one is read back (adaptive transients go through transit.rs, one at a time).
        if g.plan.transient == gyroscan::physics::plan::Transient::Fixed {
            assert!(overlapped > 0, "no batch was submitted while another was in flight");
        }
    }
}

/// `transient = "shoot"` on the GPU (f32 transient, windows and tangents; the period map's
/// residual in f64): the rows of a map across λ_c agree with the CPU's shoot within the GPU
/// tolerances of README, the same verdict wherever λ is farther than 1e-4 from λ_c, nearly
/// every point settled by Newton on both.
#[test]
fn gpu_shoot_rows_agree_with_the_cpu_shoot() {
    use gyroscan::physics::observables::SettledBy;
    let Some(gpu) = gpu() else { return };
    let grid = Grid::from_toml(
        "[model]\nOmega_z = 308.0\n[axes]\nA_d = [5e-4, 1e-3, 2e-3]\n\
         lambda = [-0.9, -0.895, -0.89, -0.885, -0.882, -0.875, -0.87, -0.86]\n\
         [integration]\ntransient = \"shoot\"\n",
    )
    .unwrap();
    let cpu = gyroscan::engine::backend::cpu::CpuBackend::new(2).unwrap();
    let c = gyroscan::engine::evaluate::points(&cpu, &grid, 0..grid.len()).unwrap();
    let g = gyroscan::engine::evaluate::points(&gpu, &grid, 0..grid.len()).unwrap();
    let index: Vec<usize> = (0..grid.len()).collect();
    let r = Report::compare(&c, &g, &index);
    eprintln!("{}", r.render());
    assert!(r.amp <= AMP_TOL, "amp {}", r.amp);
    assert!(r.phase <= PHASE_TOL, "phase {}", r.phase);
    assert!(r.mean_rms <= MEAN_TOL, "mean {}", r.mean_rms);
    assert!(r.statuses.is_empty());
    for (i, (a, b)) in c.iter().zip(&g).enumerate() {
        let m = grid.point(i).model;
        // λ_c ≈ −0.8837 at A_d = 1e-3 and moves by under 1e-3 over this A_d range.
        if (m.lambda + 0.8836).abs() > 2e-3 {
            assert_eq!(classify(a), classify(b), "A_d {} λ {}", m.a_d, m.lambda);
        }
    }
    for rows in [&c, &g] {
        let shot = rows.iter().filter(|o| o.shooting.unwrap().by == SettledBy::Shoot).count();
        assert!(shot >= 22, "{shot} of 24 by Newton");
    }
}

/// `gyroscan validate` on the example map with `transient = "shoot"`: each backend shoots (the
/// CPU's is the reference), rows compared as orbits up to the ring's symmetries; every point
/// that both settled by Newton within the GPU tolerances, at most a handful next to λ_c left to
/// integration on one of them (6 of 2048 measured on lavapipe).
#[test]
fn gpu_validate_passes_on_the_shoot_example_map() {
    let Some(gpu) = gpu() else { return };
    let text = std::fs::read_to_string("examples/adlambda.toml").unwrap();
    let text = text.replace("transient_periods = 1000", "transient = \"shoot\"");
    let text = text.replace("measure_periods = 100\n", "");
    let grid = Grid::from_toml(&text).unwrap();
    let index: Vec<usize> = (0..grid.len()).collect();
    let r = gyroscan::analyses::validate::compare_backends(&grid, &gpu, 2, &index).unwrap();
    eprintln!("{}", r.render());
    assert!(r.passed(), "{}", r.render());
    let off = r.off_orbit.as_ref().expect("a shoot grid compares orbits");
    assert!(off.len() <= 20, "{} of 2048 points not settled by Newton on both", off.len());
    assert!(r.verdicts.is_empty() && r.statuses.is_empty());
}

/// `validate --out` and `bench --out` write their JSON documents to the file (what the Python
/// package reads back): the report's deviations within its tolerances and `passed`, the
/// bench's runs; nothing of it on stdout for bench.
#[test]
fn validate_and_bench_write_their_json_to_out() {
    let Some(_gpu) = gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("g.toml"),
        "[axes]\nlambda = [-0.9, -0.87]\n[integration]\ntransient_periods = 100\nmeasure_periods = 20\n",
    )
    .unwrap();
    let o = common::gyroscan(d, &["validate", "--grid", "g.toml", "--out", "v.json"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("v.json")).unwrap()).unwrap();
    assert_eq!(v["passed"], true);
    assert_eq!(v["points"], 2);
    assert!(v["amplitude"].as_f64().unwrap() <= v["tolerances"]["amplitude"].as_f64().unwrap());
    assert_eq!(v["device"]["kind"], "gpu");
    let args = ["bench", "--rings", "64", "--periods", "4", "--n", "3", "--out", "b.json"];
    let o = common::gyroscan(d, &args);
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(o.stdout.is_empty(), "{}", String::from_utf8_lossy(&o.stdout));
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("b.json")).unwrap()).unwrap();
    let kinds: Vec<&str> = b["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["device"]["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["cpu", "gpu"]);
}
