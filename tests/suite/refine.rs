//! Maps that refine themselves where the region changes (`[refine]`).

use crate::common;

use gyroscan::analyses::boundary::locate;
use gyroscan::engine::backend::cpu::CpuBackend;
use gyroscan::grid::Grid;
use gyroscan::physics::classify::classify;

const MAP: &str = "[model]\nOmega_z = 308.0\n[axes]\nA_d = { from = 1.0e-4, to = 2.0e-3, steps = 9 }\nlambda = { from = -0.90, to = -0.86, steps = 9 }\n[integration]\ntransient_periods = 1000\nmeasure_periods = 100\nseed = 1\n";

/// The (A_d, λ) map from 9 × 9 refined 3 levels on `class`, against the uniform scan of its
/// finest lattice (65 × 65): every evaluated point's row is the uniform scan's, byte for byte
/// (a point's result does not depend on the level that first needed it); the class of every
/// finest-lattice point (its owner's where it was not evaluated) is the uniform scan's at
/// every point farther than 1e-4 from λ_c; the split/synchronized edge of every A_d row lies
/// within one finest spacing of `boundary`'s λ_c; and it costs under 10 % of the uniform
/// scan's points.
#[test]
fn a_refined_map_is_the_uniform_one_for_a_tenth_of_the_points() {
    let grid = Grid::from_toml(&format!("{MAP}[refine]\nlevels = 3\n")).unwrap();
    let cpu = CpuBackend::new(2).unwrap();
    let refined = gyroscan::analyses::refine::refine(&cpu, &grid).unwrap();
    let fine = Grid::from_toml(&MAP.replace("steps = 9", "steps = 65")).unwrap();
    let uniform = gyroscan::engine::evaluate::points(&cpu, &fine, 0..fine.len()).unwrap();
    assert!(refined.points.len() * 10 < fine.len(), "{} points", refined.points.len());
    for (ix, r) in &refined.points {
        let i = ix[0] * 65 + ix[1];
        assert_eq!(r[..r.len() - 3], gyroscan::output::row(&fine, i, &uniform[i])[..]);
    }
    let h = 0.04 / 64.0;
    let (mut far, mut agree) = (0, 0);
    for a in 0..65 {
        let a_d = fine.axes[0].value(a);
        let m = gyroscan::physics::model::Physical { a_d, omega_z: 308.0, ..Default::default() };
        let c = locate(&m, &fine.plan, -0.90, -0.86, 1e-9).lambda_c;
        let mut edge = None;
        for l in 0..65 {
            let owner = refined.class_at(&[a, l]).unwrap();
            let truth = classify(&uniform[a * 65 + l]).name();
            if (fine.axes[1].value(l) - c).abs() > 1e-4 {
                far += 1;
                agree += (owner == truth) as usize;
            }
            if l > 0 {
                let before = refined.class_at(&[a, l - 1]).unwrap();
                if before != owner && edge.is_none() {
                    edge = Some(fine.axes[1].value(l));
                }
            }
        }
        let edge = edge.expect("an edge in every row");
        assert!(
            edge - h - 1e-12 <= c && c <= edge + 1e-12 + h,
            "A_d = {a_d}: edge at {edge}, λ_c = {c}"
        );
    }
    assert!(agree as f64 >= 0.995 * far as f64, "{agree} of {far}");
}

/// The command: the long CSV with `level` and the finest-lattice index of every axis, the
/// record with the points per level; bad `[refine]` keys refused naming them (exit 2, nothing
/// written); `max_points` stops with the levels done written.
#[test]
fn scan_writes_the_refined_map_and_refuses_bad_refine_keys() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("r.toml"), format!("{MAP}[refine]\nlevels = 2\n")).unwrap();
    let o = common::gyroscan(d, &["scan", "--grid", "r.toml", "--backend", "cpu"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let mut r = csv::Reader::from_path(d.join("r.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(h[h.len() - 3..], ["level", "i_A_d", "i_lambda"]);
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    let level0 = rows.iter().filter(|x| &x[h.len() - 3] == "0").count();
    assert_eq!(level0, 81);
    assert!(rows.iter().all(|x| x[h.len() - 2].parse::<usize>().unwrap() <= 32));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("r.json")).unwrap()).unwrap();
    assert_eq!(json["notes"][0], "level 0: 81 points");
    // `plot` of a refined CSV says how to draw it.
    let o = common::gyroscan(d, &["plot", "r.csv", "--x", "lambda", "--y", "A_d"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(common::stderr(&o).contains("refined map") && common::stderr(&o).contains("--png"));
    for (refine, key) in [
        ("levels = 0\n", "refine.levels"),
        ("levels = 2\non = \"nonsense\"\nthreshold = 1.0\n", "refine.on"),
        ("levels = 2\non = \"class\"\nthreshold = 1.0\n", "refine.threshold"),
        ("levels = 2\non = \"sync_error\"\n", "refine.threshold"),
        ("levels = 2\nlevel = 3\n", "refine"),
    ] {
        std::fs::write(d.join("b.toml"), format!("{MAP}[refine]\n{refine}")).unwrap();
        let o = common::gyroscan(d, &["scan", "--grid", "b.toml", "--backend", "cpu"]);
        assert_eq!(o.status.code(), Some(2), "{refine}");
        assert!(common::stderr(&o).contains(key), "{refine}: {}", common::stderr(&o));
        assert!(!d.join("b.csv").exists());
    }
    let swept = MAP.replace("seed = 1\n", "seed = 1\nsweep = \"up\"\n");
    std::fs::write(d.join("s.toml"), format!("{swept}[refine]\nlevels = 2\n")).unwrap();
    let o = common::gyroscan(d, &["scan", "--grid", "s.toml", "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2));
    let e = common::stderr(&o);
    assert!(e.contains("`refine`") && e.contains("sweep"), "{e}");
    let one =
        MAP.replace("lambda = { from = -0.90, to = -0.86, steps = 9 }", "lambda = [-0.9, -0.86]");
    std::fs::write(d.join("one.toml"), format!("{one}[refine]\nlevels = 2\n")).unwrap();
    let o = common::gyroscan(d, &["scan", "--grid", "one.toml", "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(common::stderr(&o).contains("two or three numeric axes"), "{}", common::stderr(&o));
    std::fs::write(d.join("m.toml"), format!("{MAP}[refine]\nlevels = 3\nmax_points = 150\n"))
        .unwrap();
    let o = common::gyroscan(d, &["scan", "--grid", "m.toml", "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(common::stderr(&o).contains("max_points = 150"), "{}", common::stderr(&o));
    let written = std::fs::read_to_string(d.join("m.csv")).unwrap();
    assert_eq!(written.lines().count(), 1 + 81 + 37, "levels 0 and 1 written");
    // A map the cost estimate puts past a day (10^9 transient periods a point) stops before
    // level 0, writing nothing.
    let huge = MAP.replace("transient_periods = 1000", "transient_periods = 1000000000");
    std::fs::write(d.join("h.toml"), format!("{huge}[refine]\nlevels = 2\n")).unwrap();
    let o = common::gyroscan(d, &["scan", "--grid", "h.toml", "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2));
    let e = common::stderr(&o);
    assert!(
        e.contains("more than a day") && e.contains("--force") && e.contains("nothing is written"),
        "{e}"
    );
    assert!(!d.join("h.csv").exists() && !d.join("h.json").exists());
}

/// The GPU (f32, lavapipe in CI) refines the same cells as the CPU wherever a cell's λ range
/// stays farther than 1e-4 from λ_c (at its A_d corners): only cells at the edge may differ.
#[test]
fn gpu_and_cpu_refine_the_same_cells_away_from_lambda_c() {
    let Some(gpu) = common::gpu() else { return };
    let grid = Grid::from_toml(&format!("{MAP}[refine]\nlevels = 2\n")).unwrap();
    let cpu = CpuBackend::new(2).unwrap();
    let (a, b) = (
        gyroscan::analyses::refine::refine(&cpu, &grid).unwrap(),
        gyroscan::analyses::refine::refine(&gpu, &grid).unwrap(),
    );
    let fine = &a.lattice.fine;
    let lambda_c = |i: usize| {
        let m = gyroscan::physics::model::Physical {
            a_d: fine[0].value(i),
            omega_z: 308.0,
            ..Default::default()
        };
        locate(&m, &grid.plan, -0.90, -0.86, 1e-9).lambda_c
    };
    let mut differ = 0;
    for cell in a.split.symmetric_difference(&b.split) {
        let (level, c) = cell;
        let size = a.lattice.stride >> level;
        let (l0, l1) = (fine[1].value(c[1]), fine[1].value(c[1] + size));
        let near = [c[0], c[0] + size].iter().any(|&i| {
            let lc = lambda_c(i);
            lc > l0 - 1e-4 && lc < l1 + 1e-4
        });
        assert!(near, "cell {cell:?} (λ {l0}..{l1}) split on one backend only");
        differ += 1;
    }
    assert!(a.split.len() > 10, "{}", a.split.len());
    eprintln!("{differ} of {} split cells differ, all at λ_c", a.split.len());
}

/// The README's measurement (run by hand: `cargo test --release --test refine -- --ignored
/// --nocapture`): the example map's axes from 33 × 33 refined 5 levels on `class`, against
/// 20,000 points of its 1025 × 1025 finest lattice drawn at random (seeded) and computed
/// uniformly; prints the agreement away from λ_c and the cost of each, and holds them to the
/// issue's ≥ 99.5 % for ≤ 10 % of the ring-steps (too slow for every run: 27 s here).
#[test]
#[ignore]
fn measure_the_example_map_refined_five_levels() {
    let map = "[model]\nOmega_z = 308.0\n[axes]\nA_d = { from = 1.0e-4, to = 2.0e-3, steps = 33 }\nlambda = { from = -0.90, to = -0.86, steps = 33 }\n[integration]\ntransient_periods = 1000\nmeasure_periods = 100\nseed = 1\n";
    let grid = Grid::from_toml(&format!("{map}[refine]\nlevels = 5\n")).unwrap();
    let cpu = CpuBackend::new(2).unwrap();
    let t = std::time::Instant::now();
    let refined = gyroscan::analyses::refine::refine(&cpu, &grid).unwrap();
    let refine_s = t.elapsed().as_secs_f64();
    let fine = Grid::from_toml(&map.replace("steps = 33", "steps = 1025")).unwrap();
    let mut picks: Vec<usize> = (0..20_000u64)
        .map(|k| {
            (gyroscan::physics::model::random::uniform(7, k).abs() * fine.len() as f64) as usize
                % fine.len()
        })
        .collect();
    picks.sort();
    picks.dedup();
    let models: Vec<_> = picks.iter().map(|&i| fine.point(i).model).collect();
    let t = std::time::Instant::now();
    let uniform = gyroscan::engine::evaluate::points_of(&cpu, &fine, &models).unwrap();
    let sample_s = t.elapsed().as_secs_f64();
    let (mut far, mut agree) = (0, 0);
    let mut lambda_c = std::collections::HashMap::new();
    for (&i, u) in picks.iter().zip(&uniform) {
        let (a, l) = (i / 1025, i % 1025);
        let c = *lambda_c.entry(a).or_insert_with(|| {
            let m = gyroscan::physics::model::Physical {
                a_d: fine.axes[0].value(a),
                omega_z: 308.0,
                ..Default::default()
            };
            locate(&m, &fine.plan, -0.90, -0.86, 1e-9).lambda_c
        });
        if (fine.axes[1].value(l) - c).abs() > 1e-4 {
            far += 1;
            agree += (refined.class_at(&[a, l]).unwrap() == classify(u).name()) as usize;
        }
    }
    eprintln!(
        "refined: {} points ({:?} per level) in {refine_s:.1} s; finest lattice {} points; sample {} points in {sample_s:.1} s; agreement {agree} of {far} ({:.4})",
        refined.points.len(),
        refined.per_level,
        fine.len(),
        picks.len(),
        agree as f64 / far as f64
    );
    // The issue's check: ≥ 99.5 % agreement away from λ_c for ≤ 10 % of the ring-steps.
    assert!(agree as f64 >= 0.995 * far as f64 && far > 19_000, "{agree} of {far}");
    assert!(refined.points.len() * 10 <= fine.len());
}

/// `--heatmap` and `--png` of a refined map are of its finest lattice: a 33 × 33 matrix for
/// 9 × 9 refined 2 levels, every cell its owner's class, evaluated cells their own.
#[test]
fn heatmaps_of_a_refined_map_are_of_its_finest_lattice() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("r.toml"), format!("{MAP}[refine]\nlevels = 2\n")).unwrap();
    let o = common::gyroscan(
        d,
        &["scan", "--grid", "r.toml", "--backend", "cpu", "--heatmap", "class", "--png"],
    );
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert_eq!(&std::fs::read(d.join("r.png")).unwrap()[1..4], b"PNG");
    let text = std::fs::read_to_string(d.join("r.class.csv")).unwrap();
    let m: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!((m.len(), m[0].len()), (34, 34));
    let mut r = csv::Reader::from_path(d.join("r.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let class = h.iter().position(|c| c == "class").unwrap();
    let n = h.len();
    for x in r.records().map(|x| x.unwrap()) {
        let (a, l): (usize, usize) = (x[n - 2].parse().unwrap(), x[n - 1].parse().unwrap());
        assert_eq!(m[a + 1][l + 1], &x[class], "cell ({a}, {l})");
    }
    let split = m[1..].iter().flat_map(|r| &r[1..]).filter(|c| **c == "split").count();
    assert!(split > 300 && split < 33 * 33 - 300, "{split}");
}

/// The edge of a two-axis refined map (`OUT.edge.csv`): curves through the midpoints of the
/// finest lattice's sides between cells of differing class, spanning the A_d range, every point
/// within one finest spacing of `boundary`'s λ_c at its A_d.
#[test]
fn the_edge_of_a_refined_map_follows_lambda_c() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("r.toml"), format!("{MAP}[refine]\nlevels = 3\n")).unwrap();
    let o = common::gyroscan(d, &["scan", "--grid", "r.toml", "--backend", "cpu"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let mut r = csv::Reader::from_path(d.join("r.edge.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(h, ["curve", "A_d", "lambda"]);
    let pts: Vec<(f64, f64)> = r
        .records()
        .map(|x| x.unwrap())
        .map(|x| (x[1].parse().unwrap(), x[2].parse().unwrap()))
        .collect();
    let plan = Grid::from_toml(MAP).unwrap().plan;
    let h = 0.04 / 64.0;
    for &(a_d, l) in &pts {
        let m = gyroscan::physics::model::Physical { a_d, omega_z: 308.0, ..Default::default() };
        let c = locate(&m, &plan, -0.90, -0.86, 1e-9).lambda_c;
        assert!((l - c).abs() <= h, "edge point ({a_d}, {l}), λ_c = {c}");
    }
    let (lo, hi) = pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p.0), hi.max(p.0)));
    assert_eq!((lo, hi), (1e-4, 2e-3));
}

/// A three-axis refinement over (A_d, λ, Ω_z) (an octree) finds the surface `boundary` finds
/// over (A_d, Ω_z): along λ, every (A_d, Ω_z) line of the finest lattice changes class within
/// one finest λ spacing of λ_c there, and so do the corners of its edge's triangles.
#[test]
fn a_three_axis_refinement_finds_the_boundary_surface() {
    let map = "[axes]\nA_d = { from = 1.0e-4, to = 2.0e-3, steps = 5 }\nlambda = { from = -0.90, to = -0.86, steps = 5 }\nOmega_z = { from = 0.0, to = 1000.0, steps = 3 }\n[integration]\ntransient_periods = 1000\nmeasure_periods = 100\n[refine]\nlevels = 2\n";
    let grid = Grid::from_toml(map).unwrap();
    let cpu = CpuBackend::new(2).unwrap();
    let refined = gyroscan::analyses::refine::refine(&cpu, &grid).unwrap();
    let fine = &refined.lattice.fine;
    assert_eq!((fine[0].steps, fine[1].steps, fine[2].steps), (17, 17, 9));
    let h = 0.04 / 16.0;
    for a in 0..17 {
        for w in 0..9 {
            let m = gyroscan::physics::model::Physical {
                a_d: fine[0].value(a),
                omega_z: fine[2].value(w),
                ..Default::default()
            };
            let c = locate(&m, &grid.plan, -0.90, -0.86, 1e-9).lambda_c;
            let class = |l: usize| refined.class_at(&[a, l, w]).unwrap();
            let edge = (1..17).find(|&l| class(l) != class(l - 1)).expect("an edge");
            let (l0, l1) = (fine[1].value(edge - 1), fine[1].value(edge));
            assert!(
                l0 - h <= c && c <= l1 + h,
                "A_d {}, Ω_z {}: edge {l0}..{l1}, λ_c {c}",
                m.a_d,
                m.omega_z
            );
        }
    }
    assert!(refined.points.len() < 17 * 17 * 9 / 2, "{}", refined.points.len());
    // The edge as a surface of triangles (marching tetrahedra): every 25th corner within one
    // finest λ spacing of λ_c at its (A_d, Ω_z).
    let surface = refined.surface_table(&grid).unwrap();
    assert_eq!(surface.header, ["triangle", "A_d", "lambda", "Omega_z"]);
    assert!(
        surface.rows.len() > 300 && surface.rows.len().is_multiple_of(3),
        "{}",
        surface.rows.len()
    );
    for r in surface.rows.iter().step_by(25) {
        let v: Vec<f64> = r[1..].iter().map(|c| c.parse().unwrap()).collect();
        let m =
            gyroscan::physics::model::Physical { a_d: v[0], omega_z: v[2], ..Default::default() };
        let c = locate(&m, &grid.plan, -0.90, -0.86, 1e-9).lambda_c;
        assert!((v[1] - c).abs() <= h, "surface corner {v:?}, λ_c = {c}");
    }
}

/// A refined scan killed (SIGKILL) in the middle resumes with `--resume` to the bytes of an
/// uninterrupted one: its rows go to the partial CSV a chunk at a time, and the resumed run
/// makes the same decisions from them; without `--resume` the unfinished run is not
/// overwritten.
#[test]
fn a_killed_refinement_resumes_to_the_same_bytes() {
    use std::time::{Duration, Instant};
    let slow = MAP.replace("transient_periods = 1000", "transient_periods = 8000");
    let grid = format!("{slow}[refine]\nlevels = 3\n");
    let (whole, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for d in [whole.path(), cut.path()] {
        std::fs::write(d.join("r.toml"), &grid).unwrap();
    }
    let args = ["scan", "--grid", "r.toml", "--backend", "cpu", "--chunk-points", "4", "--quiet"];
    let o = common::gyroscan(whole.path(), &args);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let d = cut.path();
    let mut child = common::bin()
        .current_dir(d)
        .args(args)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let partial = d.join(".r.csv.partial");
    let t0 = Instant::now();
    loop {
        let rows = std::fs::read_to_string(&partial).map(|t| t.lines().count()).unwrap_or(0);
        if rows > 100 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "no rows after 120 s");
        assert!(child.try_wait().unwrap().is_none(), "the scan ended before it could be killed");
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!d.join("r.csv").exists());
    let o = common::gyroscan(d, &args);
    assert_eq!(o.status.code(), Some(2));
    assert!(common::stderr(&o).contains("--resume"), "{}", common::stderr(&o));
    // Rows recorded as another backend's: the resume is refused, naming both.
    let meta = d.join(".r.csv.partial.json");
    let recorded = std::fs::read_to_string(&meta).unwrap();
    assert!(recorded.contains(r#"{"kind":"cpu","precision":"f64"}"#), "{recorded}");
    std::fs::write(
        &meta,
        recorded.replace(
            r#""kind":"cpu","precision":"f64""#,
            r#""kind":"gpu","precision":"f32","adapter":"X""#,
        ),
    )
    .unwrap();
    let o = common::gyroscan(d, &[&args[..], &["--resume"]].concat());
    assert_eq!(o.status.code(), Some(2), "{}", common::stderr(&o));
    let e = common::stderr(&o);
    assert!(
        e.contains("computed on gpu X (f32)")
            && e.contains("cpu (f64)")
            && e.contains("--allow-mixed"),
        "{e}"
    );
    std::fs::write(&meta, recorded).unwrap();
    let o = common::gyroscan(d, &[&args[..], &["--resume"]].concat());
    assert!(o.status.success(), "{}", common::stderr(&o));
    for f in ["r.csv", "r.edge.csv"] {
        let (a, b) =
            (std::fs::read(whole.path().join(f)).unwrap(), std::fs::read(d.join(f)).unwrap());
        assert!(a == b, "{f} differs after the resume");
    }
    assert!(!partial.exists(), "the partial is gone once the map is written");
    // Nor do the chunks or the threads change a byte.
    let other =
        ["scan", "--grid", "r.toml", "--backend", "cpu", "--threads", "1", "--out", "t.csv"];
    let o = common::gyroscan(d, &other);
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(std::fs::read(d.join("t.csv")).unwrap() == std::fs::read(d.join("r.csv")).unwrap());
}

/// An axis that is a list of values (Ω_z = [0, 308]) is not refined: each of its values is a
/// refinement of its own, the same as the grid at that value alone (the same points and
/// classes), and the edge has curves at each value.
#[test]
fn a_list_axis_splits_the_map_into_refinements_of_their_own() {
    let two = MAP
        .replace("Omega_z = 308.0\n", "")
        .replace("[axes]\n", "[axes]\nOmega_z = [0.0, 308.0]\n");
    let grid = Grid::from_toml(&format!("{two}[refine]\nlevels = 2\n")).unwrap();
    let alone = Grid::from_toml(&format!("{MAP}[refine]\nlevels = 2\n")).unwrap();
    let cpu = CpuBackend::new(2).unwrap();
    let (both, one) = (
        gyroscan::analyses::refine::refine(&cpu, &grid).unwrap(),
        gyroscan::analyses::refine::refine(&cpu, &alone).unwrap(),
    );
    assert_eq!(both.lattice.refined, [1, 2]);
    let at308: Vec<_> = both.points.iter().filter(|p| p.0[0] == 1).collect();
    assert_eq!(at308.len(), one.points.len());
    let class = |h: &[String]| h.iter().position(|c| c == "class").unwrap();
    let (c2, c1) = (class(&both.header), class(&one.header));
    for (a, b) in at308.iter().zip(&one.points) {
        assert_eq!(a.0[1..], b.0[..]);
        assert_eq!(a.1[c2], b.1[c1]);
    }
    assert!(both.points.iter().any(|p| p.0[0] == 0));
    let edge = both.edge_table(&grid).unwrap();
    assert_eq!(edge.header, ["Omega_z", "curve", "A_d", "lambda"]);
    assert!(edge.rows.iter().any(|r| r[0] == "0") && edge.rows.iter().any(|r| r[0] == "308"));
}
