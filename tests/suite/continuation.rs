//! `gyroscan continue`: branches of periodic orbits through their bifurcations.

use crate::common;

use gyroscan::analyses::boundary::locate;
use gyroscan::analyses::continuation::{branches, PointType, Settings};
use gyroscan::grid::{Grid, Param};
use gyroscan::physics::model::Physical;
use gyroscan::physics::plan::Plan;

/// N = 3, A_d = 1e-3, Ω_z = 308, λ from −0.86 down to −0.90: the synchronized branch has a
/// branch point at the λ_c that `boundary` bisects (within 1e-7), and continues past it as a
/// saddle (a real multiplier above 1).
#[test]
fn the_synchronized_branch_has_its_branch_point_at_lambda_c() {
    let grid = Grid::from_toml(
        "[model]\nA_d = 1.0e-3\nOmega_z = 308.0\n[axes]\nlambda = { from = -0.86, to = -0.90, steps = 2 }\n",
    )
    .unwrap();
    let found = branches(&grid, 0, Param::Lambda, Settings::for_range(0.04, 400));
    let sync = &found[0];
    let bp: Vec<f64> =
        sync.points.iter().filter(|p| p.point_type == PointType::Bp).map(|p| p.param).collect();
    let c = locate(
        &Physical { a_d: 1e-3, omega_z: 308.0, ..Physical::default() },
        &Plan::default(),
        -0.885,
        -0.882,
        1e-9,
    );
    assert_eq!(bp.len(), 1, "{bp:?}, λ_c = {}", c.lambda_c);
    assert!((bp[0] - c.lambda_c).abs() < 1e-7, "BP at {}, boundary {}", bp[0], c.lambda_c);
    let past = sync.points.iter().rfind(|p| p.param < c.lambda_c - 1e-3).unwrap();
    let f = past.floquet();
    assert!(f.max_abs > 1.0 && f.leading.1 == 0.0 && f.leading.0 > 1.0, "{f:?}");
}

/// The unidirectional ring (Ω_z = 0) loses its synchronized orbit to a torus: an `NS` where
/// `boundary` bisects the complex pair's crossing.
#[test]
fn the_unidirectional_ring_has_a_torus_at_its_flutter_threshold() {
    let grid = Grid::from_toml(
        "[model]\ncoupling = \"unidirectional\"\nOmega_z = 0.0\n[axes]\nlambda = { from = 0.0, to = 0.04, steps = 2 }\n",
    )
    .unwrap();
    let found = branches(&grid, 0, Param::Lambda, Settings::for_range(0.04, 400));
    let ns: Vec<f64> =
        found[0].points.iter().filter(|p| p.point_type == PointType::Ns).map(|p| p.param).collect();
    let model = grid.point(0).model;
    let c = locate(&model, &grid.plan, 0.0, 0.04, 1e-9);
    assert_eq!(ns.len(), 1, "{ns:?}");
    assert!((ns[0] - c.lambda_c).abs() < 1e-7, "NS at {}, boundary {}", ns[0], c.lambda_c);
}

/// A stiffening gyroscope (μ = 200 N/m³, Ω_z = 0) followed in w_d: its resonance curve bends
/// over and folds twice, at the averaged equations' saddle-nodes (first-order averaging, good to
/// ε² ≈ 1e-2 here; the folds agree to 1e-4), the branch between them unstable.
#[test]
fn a_stiffening_resonance_folds_at_the_saddle_nodes() {
    let text = "[model]\ncubic = 200.0\nOmega_z = 0.0\n[axes]\n\
                drive_frequency = { from = 4.9e4, to = 5.8e4, steps = 41 }\n[integration]\nmeasure_periods = 20\n";
    let grid = Grid::from_toml(text).unwrap();
    let found = branches(&grid, 0, Param::DriveFrequency, Settings::for_range(9e3, 2000));
    let b = &found[0];
    let folds: Vec<usize> =
        (0..b.points.len()).filter(|&i| b.points[i].point_type == PointType::Lp).collect();
    assert_eq!(
        folds.len(),
        2,
        "{:?}",
        folds.iter().map(|&i| b.points[i].param).collect::<Vec<_>>()
    );
    let (upper, lower) = (b.points[folds[0]].param, b.points[folds[1]].param);
    let table = gyroscan::analyses::response::table(&grid, None).unwrap();
    let kind = table.header.iter().position(|h| h == "kind").unwrap();
    let w = table.header.iter().position(|h| h == "drive_frequency").unwrap();
    let mut sn: Vec<f64> = table
        .rows
        .iter()
        .filter(|r| r[kind] == "saddle_node")
        .map(|r| r[w].parse().unwrap())
        .collect();
    sn.sort_by(f64::total_cmp);
    assert_eq!(sn.len(), 2);
    assert!((lower / sn[0] - 1.0).abs() < 1e-4, "lower fold {lower}, saddle-node {}", sn[0]);
    assert!((upper / sn[1] - 1.0).abs() < 1e-4, "upper fold {upper}, saddle-node {}", sn[1]);
    // Between the folds the middle branch is a saddle.
    let middle = &b.points[(folds[0] + folds[1]) / 2];
    assert!(!middle.stable() && middle.param > lower && middle.param < upper);
    assert!(b.points[folds[0] - 3].stable() && b.points[folds[1] + 3].stable());
}

/// The command: a CSV with one row per point and its point type, and the JSON beside it saying
/// how each branch ended; a grid without the axis is refused naming it.
#[test]
fn continue_writes_the_branches_and_refuses_a_missing_axis() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("c.toml"),
        "[model]\nA_d = 1.0e-3\n[axes]\nlambda = { from = -0.86, to = -0.90, steps = 2 }\n",
    )
    .unwrap();
    let o = common::gyroscan(d, &["continue", "--grid", "c.toml", "--along", "lambda"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let text = std::fs::read_to_string(d.join("c.branches.csv")).unwrap();
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(h[..4], ["branch", "parent_branch", "start", "lambda"]);
    let kinds: Vec<String> = r.records().map(|x| x.unwrap()[h.len() - 1].to_string()).collect();
    assert_eq!(kinds.iter().filter(|k| *k == "BP").count(), 1);
    assert_eq!(kinds.last().map(String::as_str), Some("end"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("c.branches.json")).unwrap()).unwrap();
    assert_eq!(json["command"], "continue");
    assert!(json["notes"][0].as_str().unwrap().contains("the end of the lambda range"), "{json}");
    let o = common::gyroscan(d, &["continue", "--grid", "c.toml", "--along", "A_d"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(common::stderr(&o).contains("has no `A_d` axis"), "{}", common::stderr(&o));
}

/// At the pitchfork the buckled branch with two gyroscopes alike leaves the synchronized one:
/// followed (switching along the kernel of M − I in gyroscopes 2 = 3), it is stable, carries
/// the scan's `abb`-type pattern, and its buckling is the one a long scan settles into below
/// λ_c (the RMS spread of the means, which does not depend on which gyroscope is the odd one,
/// within 1e-4).
#[test]
fn the_stable_buckled_branch_is_the_state_the_scan_falls_onto() {
    let grid = Grid::from_toml(
        "[model]\nA_d = 1.0e-3\nOmega_z = 308.0\n[axes]\nlambda = { from = -0.86, to = -0.90, steps = 2 }\n",
    )
    .unwrap();
    let found = branches(&grid, 0, Param::Lambda, Settings::for_range(0.04, 400));
    let buckled: Vec<_> = found.iter().filter(|b| b.start == "BP").collect();
    assert_eq!(buckled.len(), 2, "{:?}", found.iter().map(|b| &b.end).collect::<Vec<_>>());
    let b = buckled[0];
    assert_eq!(b.parent, Some(0));
    assert!(b.end.contains("the end of the lambda range"), "{}", b.end);
    let p = b
        .points
        .iter()
        .min_by(|x, y| (x.param + 0.89).abs().total_cmp(&(y.param + 0.89).abs()))
        .unwrap();
    assert!(p.stable() && (p.param + 0.89).abs() < 2e-3, "{} {:?}", p.param, p.floquet());
    let model = {
        let mut m = grid.point(0).model;
        m.lambda = p.param;
        m
    };
    let o = gyroscan::analyses::continuation::observables(
        &grid.point(0).model,
        Param::Lambda,
        &grid.plan,
        p,
    );
    assert_eq!(gyroscan::physics::classify::pattern(&o), "abb");
    let long = Plan { transient_periods: 20_000, ..grid.plan.clone() };
    let scan = gyroscan::physics::integrate::integrate::<f64>(
        &model,
        &long,
        &gyroscan::physics::plan::initial_state(&model, &long, None),
    );
    let spread = |m: &[f64]| {
        let mean = m.iter().sum::<f64>() / m.len() as f64;
        (m.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / m.len() as f64).sqrt()
    };
    let (a, s) = (spread(&o.mean_x), spread(&scan.mean_x));
    assert!((a / s - 1.0).abs() < 1e-4, "branch {a}, scan {s} ({:?})", scan.mean_x);
}

/// The second branch out of N = 3's pitchfork is the (0, +s, −s) saddle (the paper's other
/// buckled solution set), followed by its half-period condition: gyroscope 1 unbuckled and
/// 2, 3 opposite (to 1e-12 of the buckling), every point a fixed point of the whole period's
/// map, one real multiplier above 1 from the start (the orientation mode that turns it into
/// (a, b, b), the stable branch's multiplier 1 − ε mirrored), near 1 + 2e-4 at λ = −0.884 and
/// growing as (λ_c − λ)²; no branch point of its own; pattern `abc`.
#[test]
fn the_saddle_branch_is_unbuckled_in_one_gyroscope_and_unstable() {
    let grid = Grid::from_toml(
        "[model]\nA_d = 1.0e-3\nOmega_z = 308.0\n[axes]\nlambda = { from = -0.86, to = -0.90, steps = 2 }\n",
    )
    .unwrap();
    let found = branches(&grid, 0, Param::Lambda, Settings::for_range(0.04, 400));
    let lambda_c = found[0].points.iter().find(|p| p.point_type == PointType::Bp).unwrap().param;
    let saddle: Vec<_> =
        found.iter().filter(|b| b.start == "BP" && !b.points[10].stable()).collect();
    assert_eq!(saddle.len(), 1);
    let b = saddle[0];
    assert!(b.end.contains("the end of the lambda range"), "{}", b.end);
    assert!(b
        .points
        .iter()
        .all(|p| matches!(p.point_type, PointType::Regular | PointType::End(_))));
    let model = &grid.point(0).model;
    let excess = |lambda: f64| {
        let p = b
            .points
            .iter()
            .min_by(|x, y| (x.param - lambda).abs().total_cmp(&(y.param - lambda).abs()))
            .unwrap();
        let o = gyroscan::analyses::continuation::observables(model, Param::Lambda, &grid.plan, p);
        let s = o.mean_x[1].abs();
        assert!(s > 1e-3 && o.mean_x[0].abs() < 1e-12 * s.max(1.0) + 1e-15, "{:?}", o.mean_x);
        assert!((o.mean_x[1] + o.mean_x[2]).abs() < 1e-12, "{:?}", o.mean_x);
        assert_eq!(gyroscan::physics::classify::pattern(&o), "abc");
        // A fixed point of the full period, not only of the half-period condition.
        let m = Physical { lambda: p.param, ..model.clone() };
        let (next, _) = gyroscan::physics::floquet::period_map(&m, &grid.plan, &p.state);
        let size = p.state.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let gap = next.iter().zip(&p.state).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        assert!(gap < 1e-9 * size, "P(u) - u = {gap} at {}", p.param);
        let f = p.floquet();
        assert!(f.leading.1 == 0.0 && f.leading.0 > 1.0, "{f:?}");
        (p.param, f.max_abs - 1.0)
    };
    let (l1, e1) = excess(-0.884);
    assert!((1e-4..4e-4).contains(&e1), "μ - 1 = {e1} at {l1}");
    let (l2, e2) = excess(lambda_c - 2.0 * (lambda_c - l1));
    let ratio = (e2 / e1) / ((lambda_c - l2) / (lambda_c - l1)).powi(2);
    assert!(
        (ratio - 1.0).abs() < 0.25,
        "(μ - 1) ∝ (λ_c - λ)^2 off by {ratio}: {e1} at {l1}, {e2} at {l2}"
    );
}

/// N = 4 and N = 8: the synchronized branch's first `BP` is at `boundary`'s λ_c, and the branch
/// switched onto there carries the alternating pattern (+s, −s, …), stable.
#[test]
fn even_rings_branch_onto_the_alternating_pattern() {
    for n in [4, 8] {
        let grid = Grid::from_toml(&format!(
            "[model]\nn = {n}\nA_d = 1.0e-3\nOmega_z = 308.0\n[axes]\nlambda = {{ from = -0.60, to = -0.70, steps = 2 }}\n"
        ))
        .unwrap();
        let found = branches(&grid, 0, Param::Lambda, Settings::for_range(0.1, 400));
        let bp = found[0].points.iter().find(|p| p.point_type == PointType::Bp).unwrap();
        let c = locate(&grid.point(0).model, &grid.plan, -0.70, -0.60, 1e-9);
        assert!(
            (bp.param - c.lambda_c).abs() < 1e-7,
            "N = {n}: BP {}, boundary {}",
            bp.param,
            c.lambda_c
        );
        let switched = found.iter().find(|b| b.start == "BP").expect("a switched branch");
        let p = &switched.points[switched.points.len() / 2];
        let o = gyroscan::analyses::continuation::observables(
            &grid.point(0).model,
            Param::Lambda,
            &grid.plan,
            p,
        );
        assert_eq!(gyroscan::physics::classify::pattern(&o), "ab".repeat(n / 2), "N = {n}");
        assert!(p.stable() && o.mean_x[0] * o.mean_x[1] < 0.0, "N = {n}: {:?}", o.mean_x);
    }
}

/// `continue --png` and `plot branches.csv` draw the bifurcation diagram: every branch in the
/// legend by its pattern, the branch point marked, the saddle dashed (many short segments) and
/// the stable buckled branch solid; a CSV of two A_d rows asks which one.
#[test]
fn the_bifurcation_diagram_draws_every_branch_and_its_branch_point() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("c.toml"),
        "[model]\nOmega_z = 308.0\n[axes]\nA_d = { from = 1.0e-3, to = 1.1e-3, steps = 2 }\nlambda = { from = -0.86, to = -0.90, steps = 2 }\n",
    )
    .unwrap();
    let o = common::gyroscan(d, &["continue", "--grid", "c.toml", "--along", "lambda", "--png"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let png = std::fs::read(d.join("c.branches.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let plot = ["plot", "c.branches.csv", "--x", "lambda", "--y", "mean_x_2", "--out", "b.svg"];
    let o = common::gyroscan(d, &plot);
    assert_eq!(o.status.code(), Some(2));
    assert!(common::stderr(&o).contains("--where A_d="), "{}", common::stderr(&o));
    assert!(!d.join("b.svg").exists());
    let o = common::gyroscan(d, &[&plot[..], &["--where", "A_d=1e-3"]].concat());
    assert!(o.status.success(), "{}", common::stderr(&o));
    let texts = common::svg_texts(&d.join("b.svg"));
    let text = std::fs::read_to_string(d.join("b.svg")).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    for want in [
        "λ (N/m)",
        "mean_x_2 (m)",
        "BP",
        "branch 0, the scan orbit: aaa",
        "branch 1, from the BP of 0: abb",
        "branch 2, from the BP of 0: abc",
    ] {
        assert!(texts.iter().any(|t| t == want), "no text `{want}` in the SVG: {texts:?}");
    }
    assert_eq!(texts.iter().filter(|t| *t == "BP").count(), 1);
    // The legend's sample line of each branch gives its colour; count the branch's segments.
    let lines: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .filter_map(|n| n.attribute("stroke"))
        .collect();
    let count = |c: &str| lines.iter().filter(|s| **s == c).count();
    let colours: Vec<&str> = {
        let mut v: Vec<&str> = lines.iter().copied().filter(|s| *s != "#000000").collect();
        v.dedup();
        v.sort();
        v.dedup();
        v
    };
    assert_eq!(colours.len(), 3, "{colours:?}");
    let segments: Vec<usize> = colours.iter().map(|c| count(c)).collect();
    assert!(segments.iter().filter(|&&k| k > 20).count() == 2, "{segments:?}");
    assert!(segments.iter().any(|&k| k < 6), "{segments:?}");
}

/// `continue --locus A_d`: the branch point of N = 3's synchronized orbit continued in
/// (λ, A_d) as one curve from A_d = 1e-3 to 3e-3, ending on the range's edge; each of its
/// points is where `boundary` bisects λ_c at that A_d (within 1e-7), with its multiplier at 1
/// (within 1e-9); the CSV is laid out as a boundary CSV, so `plot --boundary` draws it over a
/// map; a locus along the same parameter is refused.
#[test]
fn the_branch_point_continues_as_the_lambda_c_curve_of_a_d() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("l.toml"),
        "[model]\nOmega_z = 308.0\n[axes]\nA_d = { from = 1.0e-3, to = 3.0e-3, steps = 2 }\nlambda = { from = -0.80, to = -1.0, steps = 2 }\n",
    )
    .unwrap();
    let args = ["continue", "--grid", "l.toml", "--along", "lambda", "--locus", "A_d"];
    let o = common::gyroscan(d, &args);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let mut r = csv::Reader::from_path(d.join("l.locus.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(h, ["curve", "branch", "kind", "A_d", "lambda_c", "multiplier", "point_type"]);
    let rows: Vec<Vec<f64>> = r
        .records()
        .map(|x| {
            let x = x.unwrap();
            assert_eq!(&x[2], "BP");
            [0, 1, 3, 4, 5].iter().map(|&i| x[i].parse().unwrap()).collect()
        })
        .collect();
    assert!(rows.len() >= 10 && rows.iter().all(|x| x[0] == 0.0), "{rows:?}");
    assert_eq!((rows[0][2], rows.last().unwrap()[2]), (1e-3, 3e-3));
    for x in [&rows[0], &rows[rows.len() / 2], rows.last().unwrap()] {
        let m = Physical { a_d: x[2], omega_z: 308.0, ..Physical::default() };
        let c = locate(&m, &Plan::default(), x[3] - 1e-3, x[3] + 1e-3, 1e-10);
        assert!(
            (x[3] - c.lambda_c).abs() < 1e-7,
            "A_d = {}: locus {}, boundary {}",
            x[2],
            x[3],
            c.lambda_c
        );
        assert!((x[4] - 1.0).abs() < 1e-9, "{x:?}");
    }
    // λ_c moves with the amplitude: a stiffer orbit needs more coupling.
    assert!(rows.last().unwrap()[3] < rows[0][3] - 1e-3, "{rows:?}");
    std::fs::write(
        d.join("m.csv"),
        "A_d,lambda,class\n1e-3,-0.9,split\n3e-3,-0.9,split\n1e-3,-0.87,synchronized\n3e-3,-0.87,synchronized\n",
    )
    .unwrap();
    let o = common::gyroscan(
        d,
        &[
            "plot",
            "m.csv",
            "--x",
            "lambda",
            "--y",
            "A_d",
            "--boundary",
            "l.locus.csv",
            "--out",
            "m.png",
        ],
    );
    assert!(o.status.success(), "{}", common::stderr(&o));
    let same = ["continue", "--grid", "l.toml", "--along", "lambda", "--locus", "lambda"];
    let o = common::gyroscan(d, &same);
    assert_eq!(o.status.code(), Some(2));
    assert!(common::stderr(&o).contains("--locus lambda"), "{}", common::stderr(&o));
}

/// The Newton steps' Jacobians from the GPU (f32, lavapipe in CI), batched over the rows, the
/// residuals in f64: the same branches as the CPU's (number, patterns), the branch point where
/// the CPU puts it (within 1e-9: special points are located with f64 Jacobians either way),
/// every point an orbit to f64 accuracy (|P(u) − u| < 1e-9 |u|), and its `stable` the f64
/// multipliers' verdict; three rows of A_d in one batch per Newton step.
#[test]
fn gpu_jacobians_follow_the_cpu_branches() {
    use gyroscan::analyses::continuation::branches_on;
    use gyroscan::engine::orbit::{Batcher, Seat};
    let Some(gpu) = common::gpu() else { return };
    let grid = Grid::from_toml(
        "[model]\nOmega_z = 308.0\n[axes]\nA_d = { from = 1.0e-3, to = 1.2e-3, steps = 3 }\nlambda = { from = -0.86, to = -0.90, steps = 2 }\n",
    )
    .unwrap();
    let settings = Settings::for_range(0.04, 400);
    let rows: Vec<usize> = (0..grid.len()).filter(|&i| grid.point(i).coords[1] == -0.86).collect();
    assert_eq!(rows.len(), 3);
    let batcher = Batcher::new(&gpu, &grid.plan, rows.len());
    let on_gpu: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = rows
            .iter()
            .map(|&i| {
                let b = &batcher;
                let grid = &grid;
                s.spawn(move || {
                    let _seat = Seat(b);
                    branches_on(grid, i, Param::Lambda, settings, Some(b))
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let ((batches, largest), error) = batcher.finish();
    assert!(error.is_none(), "{error:?}");
    assert_eq!(largest, 3, "{batches} batches");
    for (&i, g) in rows.iter().zip(&on_gpu) {
        let c = branches(&grid, i, Param::Lambda, settings);
        let model = grid.point(i).model;
        let pattern = |b: &gyroscan::analyses::continuation::Branch| {
            let p = &b.points[b.points.len() / 2];
            let o =
                gyroscan::analyses::continuation::observables(&model, Param::Lambda, &grid.plan, p);
            gyroscan::physics::classify::pattern(&o)
        };
        assert_eq!(g.len(), c.len());
        for (gb, cb) in g.iter().zip(&c) {
            assert_eq!(pattern(gb), pattern(cb));
            let bps = |b: &gyroscan::analyses::continuation::Branch| -> Vec<f64> {
                b.points.iter().filter(|p| p.point_type == PointType::Bp).map(|p| p.param).collect()
            };
            let (x, y) = (bps(gb), bps(cb));
            assert_eq!(x.len(), y.len());
            assert!(x.iter().zip(&y).all(|(a, b)| (a - b).abs() < 1e-9), "GPU {x:?}, CPU {y:?}");
            for p in gb.points.iter().step_by(7) {
                let m = Physical { lambda: p.param, ..model.clone() };
                let (next, mono) = gyroscan::physics::floquet::period_map(&m, &grid.plan, &p.state);
                let size = p.state.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                let gap = next.iter().zip(&p.state).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
                assert!(gap < 1e-9 * size, "P(u) - u = {gap} at {}", p.param);
                let exact = gyroscan::physics::floquet::leading(mono);
                if (exact.max_abs - 1.0).abs() > 1e-4 {
                    assert_eq!(p.stable(), exact.max_abs < 1.0, "{} {exact:?}", p.param);
                }
            }
        }
    }
}

/// `continue --locus A_d` at the folds of the stiffening resonance (μ = 200, Ω_z = 0): both
/// folds continued in (w_d, A_d) from A_d = 1e-3 down to 5e-4 on the augmented system (orbit
/// condition and the fold's multiplier at 1) to the range's edge, each point's multiplier 1
/// within 1e-9; at the
/// middle point of each curve a fresh one-parameter continuation at that A_d puts its fold at
/// the same w_d within 1e-7 relative; the folds move together as the drive weakens, and below
/// the cusp they meet at (the averaged equations' within 3 %) they are one curve.
#[test]
fn the_folds_of_a_stiffening_resonance_continue_in_the_drive_amplitude() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model = "[model]\ncubic = 200.0\nOmega_z = 0.0\n";
    let w = "drive_frequency = { from = 4.9e4, to = 5.8e4, steps = 41 }\n[integration]\nmeasure_periods = 20\n";
    std::fs::write(
        d.join("f.toml"),
        format!("{model}[axes]\nA_d = {{ from = 1.0e-3, to = 0.5e-3, steps = 2 }}\n{w}"),
    )
    .unwrap();
    let args = ["continue", "--grid", "f.toml", "--along", "drive_frequency", "--locus", "A_d"];
    let o = common::gyroscan(d, &args);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let mut r = csv::Reader::from_path(d.join("f.locus.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    let curve = |c: &str| -> Vec<(f64, f64, f64)> {
        rows.iter()
            .filter(|x| &x[0] == c && &x[2] == "LP")
            .map(|x| (x[3].parse().unwrap(), x[4].parse().unwrap(), x[5].parse().unwrap()))
            .collect()
    };
    let (upper, lower) = (curve("0"), curve("1"));
    assert!(upper.len() > 5 && lower.len() > 5, "{upper:?} {lower:?}");
    for (_, _, mu) in upper.iter().chain(&lower) {
        assert!((mu - 1.0).abs() < 1e-9, "{mu}");
    }
    let last = |c: &[(f64, f64, f64)]| c.last().unwrap().0;
    assert!(last(&upper) == 5e-4 && last(&lower) == 5e-4, "{upper:?} {lower:?}");
    let gap = |a: f64| {
        let at = |c: &[(f64, f64, f64)]| {
            c.iter().min_by(|x, y| (x.0 - a).abs().total_cmp(&(y.0 - a).abs())).unwrap().1
        };
        at(&upper) - at(&lower)
    };
    assert!(gap(5.6e-4) < 0.5 * gap(1e-3), "{} {}", gap(5.6e-4), gap(1e-3));
    // Down to A_d = 1e-4 the upper fold's curve runs through the cusp, where the folds meet
    // and the bistability ends, and comes back as the lower fold's: one curve. The averaged
    // equations have both saddle-nodes 3 % above the smallest A_d on it and none 3 % below.
    std::fs::write(
        d.join("g.toml"),
        format!("{model}[axes]\nA_d = {{ from = 1.0e-3, to = 1.0e-4, steps = 2 }}\n{w}"),
    )
    .unwrap();
    let o = common::gyroscan(
        d,
        &["continue", "--grid", "g.toml", "--along", "drive_frequency", "--locus", "A_d"],
    );
    assert!(o.status.success(), "{}", common::stderr(&o));
    let mut r = csv::Reader::from_path(d.join("g.locus.csv")).unwrap();
    let through: Vec<(usize, f64)> = r
        .records()
        .map(|x| x.unwrap())
        .map(|x| (x[0].parse().unwrap(), x[3].parse().unwrap()))
        .collect();
    assert!(through.iter().all(|x| x.0 == 0), "one curve");
    assert_eq!(through.last().unwrap().1, 1e-3, "back at the top edge");
    let cusp = through.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    for (factor, count) in [(1.03, 2), (0.97, 0)] {
        let grid = Grid::from_toml(&format!(
            "{model}A_d = {:e}\n[axes]\ndrive_frequency = {{ from = 4.9e4, to = 5.8e4, steps = 401 }}\n",
            factor * cusp
        ))
        .unwrap();
        let table = gyroscan::analyses::response::table(&grid, None).unwrap();
        let kind = table.header.iter().position(|h| h == "kind").unwrap();
        let sn = table.rows.iter().filter(|r| r[kind] == "saddle_node").count();
        assert_eq!(sn, count, "A_d = {factor} x {cusp}");
    }
    for c in [&upper, &lower] {
        let (a_d, w_c, _) = c[c.len() / 2];
        let grid = Grid::from_toml(&format!("{model}A_d = {a_d:e}\n[axes]\n{w}")).unwrap();
        let found = branches(&grid, 0, Param::DriveFrequency, Settings::for_range(9e3, 2000));
        let folds: Vec<f64> = found[0]
            .points
            .iter()
            .filter(|p| p.point_type == PointType::Lp)
            .map(|p| p.param)
            .collect();
        let near = folds.iter().map(|f| (f / w_c - 1.0).abs()).fold(f64::INFINITY, f64::min);
        assert!(near < 1e-7, "A_d = {a_d}: locus {w_c}, folds {folds:?}");
    }
}
