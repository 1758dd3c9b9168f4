//! `gyroscan trace`: the waveforms of one point, from the same seeded start as its scan row.

use crate::common;

use std::fs;

use common::{gyroscan, stderr};

const GRID: &str = "[axes]\nA_d = [5e-4, 1e-3]\nlambda = { from = -0.90, to = -0.86, steps = 5 }\n\
                    [integration]\ntransient_periods = 300\nmeasure_periods = 20\n";

fn csv(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let h = r.headers().unwrap().iter().map(String::from).collect();
    let rows =
        r.records().map(|r| r.unwrap().iter().map(|c| c.parse().unwrap()).collect()).collect();
    (h, rows)
}

/// At a synchronized point (λ = −0.86), the lock-in amplitude and phase of the traced x_1 over
/// the whole measurement window are the scan row's amp_x_1 and phase_x_1 to 1e-9; the spectrum
/// of the sense output peaks at the drive frequency with the row's amplitude.
#[test]
fn the_trace_reproduces_the_row() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), GRID).unwrap();
    let o = gyroscan(d, &["scan", "--grid", "g.toml", "--backend", "cpu", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, rows) = {
        let text = fs::read_to_string(d.join("g.csv")).unwrap();
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        (h, r.records().map(|r| r.unwrap()).collect::<Vec<_>>())
    };
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    // Point 9: A_d = 1e-3, λ = −0.86, synchronized.
    let row = &rows[9];
    assert_eq!(&row[col("class")], "synchronized");
    let o = gyroscan(
        d,
        &[
            "trace",
            "--grid",
            "g.toml",
            "--where",
            "A_d=1e-3",
            "--where",
            "lambda=-0.86",
            "--periods",
            "20",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (th, samples) = csv(&fs::read_to_string(d.join("g.trace.9.csv")).unwrap());
    assert_eq!(th[..4], ["t", "x_1", "x_2", "x_3"]);
    assert_eq!(samples.len(), 20 * 64);
    let (mut s, mut c) = (0.0, 0.0);
    for (i, r) in samples.iter().enumerate() {
        let theta = 2.0 * std::f64::consts::PI * (i % 64) as f64 / 64.0;
        s += r[1] * theta.sin();
        c += r[1] * theta.cos();
    }
    let count = samples.len() as f64;
    let (a_s, a_c) = (2.0 * s / count, 2.0 * c / count);
    let amp: f64 = row[col("amp_x_1")].parse().unwrap();
    let phase: f64 = row[col("phase_x_1")].parse().unwrap();
    assert!((a_s.hypot(a_c) / amp - 1.0).abs() < 1e-9, "{} vs {amp}", a_s.hypot(a_c));
    assert!((a_c.atan2(a_s) - phase).abs() < 1e-9, "{} vs {phase}", a_c.atan2(a_s));

    let (_, spectrum) = csv(&fs::read_to_string(d.join("g.trace.9.spectrum.csv")).unwrap());
    let peak = spectrum.iter().skip(1).max_by(|a, b| a[1].total_cmp(&b[1])).unwrap();
    assert!((peak[0] / 51650.0 - 1.0).abs() < 1e-12, "peak at {}", peak[0]);
    let sense: f64 = row[col("sense_amplitude")].parse().unwrap();
    assert!((peak[1] / (3.0 * sense) - 1.0).abs() < 1e-9, "{} vs 3 × {sense}", peak[1]);

    // The waveforms as a picture: a PNG beside the CSV, or the format --picture names, with a
    // line and a legend entry per gyroscope.
    let png = image::open(d.join("g.trace.9.png")).unwrap();
    assert_eq!((png.width(), png.height()), (960, 640));
    let o = gyroscan(d, &["trace", "--grid", "g.toml", "--point", "9", "--picture", "w.svg"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = fs::read_to_string(d.join("w.svg")).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let texts: Vec<&str> = doc.descendants().filter_map(|n| n.text()).map(str::trim).collect();
    for want in ["x_1", "x_3", "y_2", "t (s)", "x_j (m)", "y_j (m)"] {
        assert!(texts.contains(&want), "no `{want}` in {texts:?}");
    }
    let lines = doc.descendants().filter(|n| n.has_tag_name("polyline")).count();
    assert!(lines >= 6, "{lines} polylines for 2 × 3 waveforms");
    let o = gyroscan(d, &["trace", "--grid", "g.toml", "--point", "9", "--picture", "w.gif"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--picture w.gif: a picture is written as .png"), "{}", stderr(&o));

    let o = gyroscan(d, &["trace", "--grid", "g.toml", "--where", "A_d=1e-3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`lambda` takes"), "{}", stderr(&o));
    let o = gyroscan(d, &["trace", "--grid", "g.toml", "--point", "10"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("points 0 to 9"), "{}", stderr(&o));
    assert!(!d.join("g.trace.10.png").exists() && !d.join("g.trace.10.csv").exists());
}
