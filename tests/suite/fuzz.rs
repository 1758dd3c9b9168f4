//! Bounded fuzzing (proptest) of what reads user files: the grid parser, and the CSV readers of
//! `plot` and `merge`. Whatever the input: no panic, no hang; an error or a usable result.

use std::path::Path;

use gyroscan::grid::Grid;
use gyroscan::output::picture::{render, PlotSpec};
use proptest::prelude::*;

/// Every key the grid file knows, and two misspelt ones.
fn keys() -> Vec<&'static str> {
    use gyroscan::grid::{AXIS_KEYS, INITIAL_KEYS, INTEGRATION_KEYS, MODEL_KEYS};
    let mut k: Vec<&str> = MODEL_KEYS.iter().chain(&INTEGRATION_KEYS).copied().collect();
    k.extend(INITIAL_KEYS.iter().chain(&AXIS_KEYS).copied());
    k.extend(["lamda", "tolerance"]);
    k
}

fn sections() -> Vec<&'static str> {
    let mut s = gyroscan::grid::SECTIONS.to_vec();
    s.push("modle");
    s
}

fn value() -> impl Strategy<Value = String> {
    let scalar = prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        (-3i64..20).prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        prop_oneof![
            Just("nan"),
            Just("inf"),
            Just("-inf"),
            Just("1e308"),
            Just("-0.0"),
            Just("5e-324")
        ]
        .prop_map(String::from),
        prop_oneof![
            Just("\"bidirectional\""),
            Just("\"log\""),
            Just("\"up\""),
            Just("\"x\""),
            Just("true")
        ]
        .prop_map(String::from),
    ];
    let array =
        prop::collection::vec(scalar.clone(), 0..5).prop_map(|v| format!("[{}]", v.join(", ")));
    let table = (scalar.clone(), scalar.clone(), (0i64..6).prop_map(|v| v.to_string()))
        .prop_map(|(a, b, c)| format!("{{ from = {a}, to = {b}, steps = {c} }}"));
    prop_oneof![scalar, array, table]
}

fn grid_text() -> impl Strategy<Value = String> {
    prop::collection::vec(
        (
            prop::sample::select(sections()),
            prop::collection::vec((prop::sample::select(keys()), value()), 0..6),
        ),
        0..4,
    )
    .prop_map(|sections| {
        let mut t = String::new();
        for (name, entries) in sections {
            t.push_str(&format!("[{name}]\n"));
            for (k, v) in entries {
                t.push_str(&format!("{k} = {v}\n"));
            }
        }
        t
    })
}

/// How many fuzzed plots were drawn (not refused), to see that drawing itself is fuzzed.
static DRAWN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

#[test]
fn some_fuzzed_plots_are_drawn() {
    plot_never_panics();
    let drawn = DRAWN.load(std::sync::atomic::Ordering::Relaxed);
    eprintln!("{drawn} fuzzed plots drawn");
    assert!(drawn >= 10, "only {drawn} fuzzed plots got past the checks");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    /// Structured grid files of known and mistyped keys with hostile values.
    #[test]
    fn grid_parser_never_panics_on_grid_like_files(text in grid_text()) {
        if let Ok(g) = Grid::from_toml(&text) {
            prop_assert!(!g.is_empty());
            let p = g.point(g.len() - 1);
            prop_assert_eq!(p.model.n >= 2, true);
            // What the manifest records reads back as the same grid.
            let again = Grid::from_toml(&g.resolved_toml());
            prop_assert_eq!(again.as_ref().ok(), Some(&g));
        }
    }

    /// Arbitrary text.
    #[test]
    fn grid_parser_never_panics_on_noise(text in "\\PC{0,200}") {
        let _ = Grid::from_toml(&text);
    }

    /// CSVs for `plot`: full lattices of odd axis values (huge, tiny, equal, negative zero)
    /// with odd cells (NaN, empty, words, extreme numbers).
    #[test]
    fn plot_never_panics(
        xs in prop::collection::vec(prop_oneof![any::<f64>(), Just(0.0), Just(-0.0), Just(5e-324), Just(1e300), Just(1.0)], 1..4),
        ys in prop::collection::vec(prop_oneof![any::<f64>(), -2.0..2.0, Just(1e-310)], 1..4),
        zs in prop::collection::vec(prop_oneof![
            any::<f64>().prop_map(|v| format!("{v:?}")),
            Just("split".to_string()), Just("NaN".to_string()), Just(String::new()),
            Just("5e-324".to_string()), Just("-1e308".to_string()), Just("0".to_string()),
        ], 9),
        log in any::<bool>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("f.csv");
        let mut text = String::from("lambda,A_d,z\n");
        let mut k = 0;
        for y in &ys {
            for x in &xs {
                text.push_str(&format!("{x:?},{y:?},{}\n", zs[k % zs.len()]));
                k += 1;
            }
        }
        std::fs::write(&csv, text).unwrap();
        let spec = PlotSpec {
            x: "lambda".into(),
            y: "A_d".into(),
            z: "z".into(),
            log,
            boundary: None,
            ..PlotSpec::default()
        };
        if render(&csv, &spec, &dir.path().join("f.png")).is_ok() {
            DRAWN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }

    /// Shard sets for `merge` with hostile manifests.
    #[test]
    fn merge_never_panics(manifests in prop::collection::vec("\\PC{0,80}", 1..4), index in 0u64..5, count in 0u64..5) {
        let dir = tempfile::tempdir().unwrap();
        let mut shards = Vec::new();
        for (k, m) in manifests.iter().enumerate() {
            let csv = dir.path().join(format!("s{k}.csv"));
            std::fs::write(&csv, "a,b\n1,2\n").unwrap();
            let body = if k == 0 {
                format!(r#"{{"grid_sha256": "{m:?}", "shard": {{"index": {index}, "count": {count}, "points": [0, 1]}}, "csv_sha256": "x"}}"#)
            } else {
                m.clone()
            };
            std::fs::write(csv.with_extension("json"), body).unwrap();
            shards.push(csv);
        }
        let out = dir.path().join("out.csv");
        prop_assert!(gyroscan::output::merge::merge(&shards, &out, gyroscan::output::Format::Csv).is_err());
        prop_assert!(!Path::new(&out).exists());
    }
}
