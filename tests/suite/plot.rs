//! `gyroscan plot` and `scan --png`: the picture shows every cell where the CSV puts it, in the
//! colour of its value.

use crate::common;

use std::fs;
use std::path::Path;

use common::{gyroscan, stderr};
use gyroscan::output::picture::{category_color, render, viridis, PlotSpec, MISSING};

fn pixel(png: &Path, (x, y): (i32, i32)) -> [u8; 3] {
    let img = image::open(png).unwrap().to_rgb8();
    img.get_pixel(x as u32, y as u32).0
}

fn spec(z: &str, log: bool) -> PlotSpec {
    PlotSpec {
        x: "lambda".into(),
        y: "A_d".into(),
        z: z.into(),
        log,
        boundary: None,
        ..PlotSpec::default()
    }
}

/// A 3 × 2 map of classes (rows in any order): each cell's centre has its class's colour,
/// lambda increasing to the right and A_d upwards.
#[test]
fn class_cells_are_drawn_where_the_csv_puts_them() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("m.csv");
    fs::write(
        &csv,
        "A_d,lambda,sync_error,class\n\
         2e-3,-0.8,1e-14,synchronized\n1e-3,-0.9,1.2,split\n1e-3,-0.8,1e-14,synchronized\n\
         2e-3,-0.9,0.9,split\n1e-3,-0.7,NaN,diverged\n2e-3,-0.7,1e-13,synchronized\n",
    )
    .unwrap();
    let png = dir.path().join("m.png");
    let layout = render(&csv, &spec("class", false), &png).unwrap();
    assert_eq!(layout.panels[0].xs, [-0.9, -0.8, -0.7]);
    assert_eq!(layout.panels[0].ys, [1e-3, 2e-3]);
    let want = [["split", "synchronized", "diverged"], ["split", "synchronized", "synchronized"]];
    for (iy, row) in want.iter().enumerate() {
        for (ix, class) in row.iter().enumerate() {
            let k = layout.legend.iter().position(|(n, _)| n == class).unwrap();
            let c = category_color(class, k);
            assert_eq!(
                pixel(&png, layout.panels[0].centers[iy][ix]),
                [c.0, c.1, c.2],
                "{class} at ({ix}, {iy})"
            );
        }
    }
    // Upwards and rightwards on the picture.
    assert!(layout.panels[0].centers[1][0].1 < layout.panels[0].centers[0][0].1);
    assert!(layout.panels[0].centers[0][2].0 > layout.panels[0].centers[0][0].0);

    // Numeric, on a log scale: the smallest value is the bottom of the map, NaN is grey.
    let layout = render(&csv, &spec("sync_error", true), &png).unwrap();
    let low = viridis(0.0);
    assert_eq!(pixel(&png, layout.panels[0].centers[0][1]), [low.0, low.1, low.2]);
    let high = viridis(1.0);
    assert_eq!(pixel(&png, layout.panels[0].centers[0][0]), [high.0, high.1, high.2]);
    assert_eq!(pixel(&png, layout.panels[0].centers[0][2]), [MISSING.0, MISSING.1, MISSING.2]);
}

#[test]
fn bad_plots_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("m.csv");
    // Two parameters besides x and y vary: one can be panels, not both.
    fs::write(
        &csv,
        "A_d,lambda,n,Omega_z,class\n1,2,3,3,split\n1,2,3,4,split\n1,2,4,3,split\n1,2,4,4,split\n",
    )
    .unwrap();
    let png = dir.path().join("m.png");
    let e = render(&csv, &spec("class", false), &png).unwrap_err();
    assert!(e.to_string().contains("other axes hold one value"), "{e}");
    assert!(e.to_string().contains("`Omega_z` takes 2 values here (3, 4)"), "{e}");
    let e = render(&csv, &spec("nope", false), &png).unwrap_err();
    assert!(e.to_string().contains("no column `nope`"), "{e}");
    fs::write(&csv, "A_d,lambda,class\n1,2,split\n").unwrap();
    let e = render(&csv, &spec("class", true), &png).unwrap_err();
    assert!(e.to_string().contains("log colouring needs a numeric column"), "{e}");
    let o = gyroscan(dir.path(), &["plot", "m.csv", "--x", "lambda", "--y", "A_d", "--z", "nope"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!dir.path().join("m.nope.png").exists());
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1, "nothing left behind");
}

/// `scan --png` maps the class over the grid's two axes: below λ_c the ring splits, above it
/// synchronizes, in the cells the CSV gives.
#[test]
fn scan_png_shows_the_boundary_where_the_csv_has_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(
        d.join("g.toml"),
        "[axes]\nA_d = [5e-4, 1e-3]\nlambda = [-0.9, -0.885, -0.88, -0.86]\n\
         [integration]\ntransient_periods = 600\nmeasure_periods = 20\nfloquet = false\n",
    )
    .unwrap();
    let o = gyroscan(
        d,
        &["scan", "--grid", "g.toml", "--out", "g.csv", "--png", "--backend", "cpu", "--quiet"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = fs::read_to_string(d.join("g.csv")).unwrap();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let h = rdr.headers().unwrap().clone();
    let ci = h.iter().position(|c| c == "class").unwrap();
    let classes: Vec<String> = rdr.records().map(|r| r.unwrap()[ci].to_string()).collect();
    assert_eq!(classes[0], "split");
    assert_eq!(classes[3], "synchronized");
    // Draw it again to learn the layout, and compare with scan's picture.
    let again = d.join("again.png");
    let layout = render(&d.join("g.csv"), &spec("class", false), &again).unwrap();
    for (k, class) in classes.iter().enumerate() {
        let (iy, ix) = (k / 4, k % 4);
        let c = layout.legend.iter().find(|(n, _)| n == class).unwrap().1;
        assert_eq!(
            pixel(&d.join("g.png"), layout.panels[0].centers[iy][ix]),
            [c.0, c.1, c.2],
            "point {k}"
        );
    }
}

/// A three-axis scan (A_d × λ × Ω_z) is sliced, never refused: one heatmap matrix per Ω_z, each
/// the matrix the two-axis scan at that Ω_z writes; `plot --where Omega_z=308` is the two-axis
/// scan's picture byte for byte (every point depends only on its own parameters and the seed),
/// and a value between the grid's takes the nearest one and says so; without `--where` the map
/// is small multiples, one panel per Ω_z, each cell in the colour of its row.
#[test]
fn a_three_axis_scan_is_sliced_by_where_and_faceted_by_value() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let three = "[axes]\nA_d = [5e-4, 1e-3, 2e-3]\nlambda = { from = -0.90, to = -0.86, steps = 5 }\n\
                 Omega_z = [0.0, 308.0]\n[integration]\ntransient_periods = 300\nmeasure_periods = 20\n";
    fs::write(d.join("t.toml"), three).unwrap();
    fs::write(d.join("two.toml"), three.replace("[0.0, 308.0]", "[308.0]")).unwrap();
    let ok = |args: &[&str]| {
        let o = gyroscan(d, args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        stderr(&o)
    };
    ok(&["scan", "--grid", "t.toml", "--heatmap", "sync_error", "--backend", "cpu"]);
    ok(&["scan", "--grid", "two.toml", "--heatmap", "sync_error", "--png", "--backend", "cpu"]);
    assert!(d.join("t.sync_error.Omega_z=0.csv").exists());
    assert_eq!(
        fs::read(d.join("t.sync_error.Omega_z=308.csv")).unwrap(),
        fs::read(d.join("two.sync_error.csv")).unwrap()
    );
    assert!(!d.join("t.sync_error.csv").exists());

    let layout = render(&d.join("t.csv"), &spec("class", false), &d.join("panels.png")).unwrap();
    let titles: Vec<_> = layout.panels.iter().map(|p| p.title.clone().unwrap()).collect();
    assert_eq!(titles, ["Ω_z = 0 rad/s", "Ω_z = 308 rad/s"]);
    let text = fs::read_to_string(d.join("t.csv")).unwrap();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let h: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    for rec in rdr.records().map(|r| r.unwrap()) {
        let num = |n: &str| rec[col(n)].parse::<f64>().unwrap();
        let p = usize::from(num("Omega_z") == 308.0);
        let panel = &layout.panels[p];
        let ix = panel.xs.iter().position(|&x| x == num("lambda")).unwrap();
        let iy = panel.ys.iter().position(|&y| y == num("A_d")).unwrap();
        let c = layout.legend.iter().find(|(n, _)| *n == rec[col("class")]).unwrap().1;
        assert_eq!(pixel(&d.join("panels.png"), panel.centers[iy][ix]), [c.0, c.1, c.2]);
    }
    let note = ok(&["plot", "t.csv", "--x", "lambda", "--y", "A_d", "--where", "Omega_z=300"]);
    assert!(note.contains("Omega_z=300: the nearest value in the CSV is 308"), "{note}");
    assert_eq!(fs::read(d.join("t.class.png")).unwrap(), fs::read(d.join("two.png")).unwrap());

    ok(&["scan", "--grid", "t.toml", "--png", "--out", "p.csv", "--backend", "cpu"]);
    assert_eq!(fs::read(d.join("p.png")).unwrap(), fs::read(d.join("panels.png")).unwrap());

    // The locus of each Ω_z goes on its own panel; a locus of another Ω_z than the map's is
    // refused, naming both values.
    ok(&["boundary", "--grid", "t.toml", "--along", "lambda"]);
    ok(&["plot", "t.csv", "--x", "lambda", "--y", "A_d", "--boundary", "t.boundary.csv"]);
    ok(&["boundary", "--grid", "two.toml", "--along", "lambda"]);
    fs::write(d.join("zero.toml"), three.replace("[0.0, 308.0]", "[0.0]")).unwrap();
    ok(&["scan", "--grid", "zero.toml", "--backend", "cpu"]);
    let o = gyroscan(
        d,
        &["plot", "zero.csv", "--x", "lambda", "--y", "A_d", "--boundary", "two.boundary.csv"],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("its locus is of Omega_z = 308, the map of Omega_z = 0"), "{err}");
    let note = ok(&[
        "scan",
        "--grid",
        "t.toml",
        "--png",
        "--where",
        "Omega_z=300",
        "--out",
        "q.csv",
        "--backend",
        "cpu",
    ]);
    assert!(note.contains("Omega_z=300: the nearest value of the grid is 308"), "{note}");
    assert_eq!(fs::read(d.join("q.png")).unwrap(), fs::read(d.join("two.png")).unwrap());
    let o = gyroscan(d, &["scan", "--grid", "t.toml", "--where", "n=3", "--heatmap", "class"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`n` is not an axis of this grid"), "{}", stderr(&o));
}

/// Honest axes: a geometrically spaced axis (a `scale = "log"` grid axis) is drawn in log
/// scale, equal steps for equal ratios, and an `n` axis [3, 4, 8] as three equal bands, not as
/// a continuous axis on which n = 8 would fill 6 to 10.
#[test]
fn log_axes_and_ring_sizes_are_drawn_as_such() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("m.csv");
    let ad: Vec<f64> = (0..6).map(|k| 1e-5 * 10f64.powf(0.5 * k as f64)).collect();
    let mut text = String::from("A_d,n,class\n");
    for a in &ad {
        for n in [3, 4, 8] {
            text.push_str(&format!("{a:e},{n},synchronized\n"));
        }
    }
    fs::write(&csv, text).unwrap();
    let spec = PlotSpec {
        x: "n".into(),
        y: "A_d".into(),
        z: "class".into(),
        log: false,
        boundary: None,
        ..PlotSpec::default()
    };
    let layout = render(&csv, &spec, &dir.path().join("m.png")).unwrap();
    let steps = |v: Vec<i32>| v.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>();
    let across = steps(layout.panels[0].centers[0].iter().map(|c| c.0).collect());
    assert!(across.iter().all(|&d| (d - across[0]).abs() <= 1 && d > 0), "n bands: {across:?}");
    let up = steps(layout.panels[0].centers.iter().map(|row| row[0].1).collect());
    assert!(up.iter().all(|&d| (d - up[0]).abs() <= 1 && d < 0), "log A_d: {up:?}");
}

/// `--size` sets the picture's pixels, a bad size is refused, and `--log` on response curves
/// is refused rather than ignored.
#[test]
fn size_is_honoured_and_log_is_never_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("m.csv"), "A_d,lambda,class\n1,2,split\n1,3,synchronized\n").unwrap();
    let args = ["plot", "m.csv", "--x", "lambda", "--y", "A_d", "--size", "1200x800"];
    let o = gyroscan(d, &[&args[..], &["--title", "a map"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(image::open(d.join("m.class.png")).unwrap().to_rgb8().dimensions(), (1200, 800));
    let o = gyroscan(d, &["plot", "m.csv", "--x", "lambda", "--y", "A_d", "--size", "12x8"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("from 200 to 10000 pixels"), "{}", stderr(&o));
    let mut response =
        String::from("source,drive_frequency,branch,kind,r_x,r_y,theta_x,theta_y,stable,status\n");
    response.push_str("averaged,1,0,point,1,1,0,0,true,ok\naveraged,2,0,point,2,1,0,0,true,ok\n");
    fs::write(d.join("r.csv"), response).unwrap();
    let o = gyroscan(d, &["plot", "r.csv", "--x", "drive_frequency", "--y", "r_x", "--log"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--log: response curves are drawn on linear axes"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("r.r_x.png").exists());
}

/// A locus is matched to its map on the model parameters neither CSV has a column for, from
/// the JSON beside each: another damping is refused naming it and both values, a locus of one
/// Ω_z on small multiples over Ω_z asks for `--where`, and a map of a fixed Ω_z picks that Ω_z's
/// rows of a locus that varies it. Without the JSON, a note says what was not checked.
#[test]
fn a_locus_is_matched_on_the_fixed_parameters_of_its_map() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[model]\nOmega_z = 308.0\n[axes]\nA_d = [1e-3, 2e-3]\n\
                lambda = { from = -0.90, to = -0.86, steps = 5 }\n\
                [integration]\ntransient_periods = 300\nmeasure_periods = 20\n";
    let write = |name: &str, text: String| fs::write(d.join(name), text).unwrap();
    write("map.toml", grid.to_string());
    write("damped.toml", grid.replace("[model]\n", "[model]\ndamping = 1.0e-6\n"));
    write("zero.toml", grid.replace("Omega_z = 308.0", "Omega_z = 0.0"));
    write(
        "omegas.toml",
        grid.replace("[model]\nOmega_z = 308.0\n", "")
            .replace("[axes]\n", "[axes]\nOmega_z = [0.0, 308.0]\n"),
    );
    let ok = |args: &[&str]| {
        let o = gyroscan(d, args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        stderr(&o)
    };
    ok(&["scan", "--grid", "map.toml", "--backend", "cpu"]);
    ok(&["scan", "--grid", "omegas.toml", "--backend", "cpu"]);
    for g in ["map", "damped", "zero", "omegas"] {
        ok(&["boundary", "--grid", &format!("{g}.toml"), "--along", "lambda"]);
    }
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("damped.boundary.json")).unwrap()).unwrap();
    assert_eq!(json["command"], "boundary");
    assert_eq!(json["fixed"]["damping"], "1e-6");
    assert_eq!(json["fixed"]["Omega_z"], "308");
    assert!(json["fixed"].get("lambda").is_none(), "{json}");
    assert_eq!(json["varying"], serde_json::json!(["A_d"]));

    let plot = |csv: &str, locus: &str, more: &[&str]| {
        let mut args = vec!["plot", csv, "--x", "lambda", "--y", "A_d", "--boundary", locus];
        args.extend(["--out", "p.png"].iter().chain(more));
        gyroscan(d, &args)
    };
    let refused = |o: std::process::Output| {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        stderr(&o)
    };
    assert!(plot("map.csv", "map.boundary.csv", &[]).status.success());
    let err = refused(plot("map.csv", "damped.boundary.csv", &[]));
    assert!(
        err.contains("its locus is of damping = 1e-6, the map of damping = 5.1472e-7"),
        "{err}"
    );

    // A map of Ω_z = 308 (in [model]) takes the rows of 308 from a locus over Ω_z; a locus
    // fixed at 0 or 308 (in [model]) on a map or on panels of another Ω_z is refused, with
    // --where for panels.
    assert!(plot("map.csv", "omegas.boundary.csv", &[]).status.success());
    let err = refused(plot("map.csv", "zero.boundary.csv", &[]));
    assert!(
        err.contains("its locus is of Omega_z = 0, the map of Omega_z = 308: compute"),
        "{err}"
    );
    let err = refused(plot("omegas.csv", "map.boundary.csv", &[]));
    assert!(
        err.contains("its locus is of Omega_z = 308, the map of Omega_z = 0: draw its panel alone with --where Omega_z=308"),
        "{err}"
    );
    let o = plot("omegas.csv", "map.boundary.csv", &["--where", "Omega_z=308"]);
    assert!(o.status.success(), "{}", stderr(&o));

    // The title says what the grid fixed: N, A_d, λ, Ω_z always, others where not Table I's.
    ok(&["scan", "--grid", "damped.toml", "--backend", "cpu"]);
    ok(&["plot", "damped.csv", "--x", "lambda", "--y", "A_d", "--out", "d.svg"]);
    let svg = fs::read_to_string(d.join("d.svg")).unwrap();
    assert!(svg.contains("class over λ and A_d, n = 3, Ω_z = 308 rad/s, c = 1e-6 N s/m"), "{svg}");

    fs::remove_file(d.join("damped.boundary.json")).unwrap();
    let note = stderr(&plot("map.csv", "damped.boundary.csv", &[]));
    assert!(note.contains("damped.boundary.json beside damped.boundary.csv: the locus is matched to the map on the CSV columns only"), "{note}");
}

/// The same map as SVG and PDF, read back by programs this project did not write: the SVG by an
/// XML parser (its labels carry the symbols and units, its ticks and legend are text, its cells
/// rects of the class colours), the PDF by poppler (`pdftotext` finds the same labels, and
/// `pdftoppm` renders each cell's centre in its class's colour where the PNG has it). `--dpi`
/// scales a PNG and marks it; on an SVG it is refused.
#[test]
fn svg_and_pdf_carry_the_labels_and_the_cells() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(
        d.join("m.csv"),
        "A_d,Omega_z,lambda,class\n\
         2e-3,308,-0.8,synchronized\n1e-3,308,-0.9,split\n1e-3,308,-0.8,synchronized\n\
         2e-3,308,-0.9,split\n1e-3,308,-0.7,diverged\n2e-3,308,-0.7,synchronized\n",
    )
    .unwrap();
    let csv = d.join("m.csv");
    let spec = spec("class", false);
    let png = render(&csv, &spec, &d.join("m.png")).unwrap();
    let svg = render(&csv, &spec, &d.join("m.svg")).unwrap();
    assert_eq!(svg.panels[0].centers, png.panels[0].centers);
    let texts = common::svg_texts(&d.join("m.svg"));
    let text = fs::read_to_string(d.join("m.svg")).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    for want in ["λ (N/m)", "A_d (N)", "class over λ and A_d, Ω_z = 308 rad/s", "-0.80", "split"]
    {
        assert!(texts.iter().any(|t| t == want), "no text `{want}` in the SVG: {texts:?}");
    }
    let fills: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("rect"))
        .filter_map(|n| n.attribute("fill"))
        .collect();
    for (name, c) in &png.legend {
        let hex = format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        assert!(fills.iter().any(|f| f.eq_ignore_ascii_case(&hex)), "no {name} cell {hex}");
    }

    let o = gyroscan(d, &["plot", "m.csv", "--x", "lambda", "--y", "A_d", "--dpi", "192"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let big = image::open(d.join("m.class.png")).unwrap();
    assert_eq!((big.width(), big.height()), (1920, 1280));
    let bytes = fs::read(d.join("m.class.png")).unwrap();
    let phys = bytes.windows(4).position(|w| w == b"pHYs").expect("a pHYs chunk");
    // 192 per inch is 7559 per metre, in x and in y.
    assert_eq!(&bytes[phys + 4..phys + 13], &[0, 0, 0x1d, 0x87, 0, 0, 0x1d, 0x87, 1]);
    let o = gyroscan(
        d,
        &["plot", "m.csv", "--x", "lambda", "--y", "A_d", "--dpi", "300", "--out", "m2.svg"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("has no resolution; drop --dpi"), "{}", stderr(&o));
    let o = gyroscan(d, &["plot", "m.csv", "--x", "lambda", "--y", "A_d", "--out", "m.jpg"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("written as .png, .svg or .pdf"), "{}", stderr(&o));

    let pdf = render(&csv, &spec, &d.join("m.pdf")).unwrap();
    assert_eq!(pdf.panels[0].centers, png.panels[0].centers);
    if !common::tool("pdftotext") {
        return;
    }
    let o = std::process::Command::new("pdftotext").arg(d.join("m.pdf")).arg("-").output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    for want in ["λ (N/m)", "A_d (N)", "class over λ and A_d, Ω_z = 308 rad/s", "-0.80", "split"]
    {
        assert!(text.contains(want), "pdftotext finds no `{want}`: {text}");
    }
    // At 96 dpi a PDF pixel is the PNG's.
    let o = std::process::Command::new("pdftoppm")
        .args(["-png", "-r", "96", "-singlefile"])
        .arg(d.join("m.pdf"))
        .arg(d.join("page"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (iy, row) in png.panels[0].centers.iter().enumerate() {
        for (ix, &at) in row.iter().enumerate() {
            assert_eq!(pixel(&d.join("page.png"), at), pixel(&d.join("m.png"), at), "({ix}, {iy})");
        }
    }
}
