//! Parquet output: the CSV's values typed (f64 bits, integers, booleans, strings, nulls for
//! empty cells), the grid in the metadata, byte-deterministic whatever the chunks and threads,
//! shards merged to the unsharded file's bytes, read back by `plot` and by pyarrow (a killed
//! Parquet scan resumed to the same bytes: tests/resume.rs).

use crate::common;

use std::fs;
use std::path::Path;

use common::{gyroscan, stderr};
use parquet::basic::{LogicalType, Type as Physical};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;

/// Split, synchronized and (with Floquet) multipliers: every kind of column a scan has.
const SMALL: &str =
    "[axes]\nA_d = [5.0e-4, 1.0e-3]\nlambda = { from = -0.90, to = -0.86, steps = 9 }\n\
     [integration]\ntransient_periods = 300\nmeasure_periods = 20\n";

fn run(d: &Path, args: &[&str]) {
    let o = gyroscan(d, args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
}

/// A Parquet file read with the parquet crate: its header, the physical type and logical type
/// of every column, its rows and its key-value metadata.
struct Read {
    header: Vec<String>,
    types: Vec<(Physical, Option<LogicalType>)>,
    rows: Vec<Vec<Field>>,
    metadata: Vec<(String, String)>,
}

fn read(path: &Path) -> Read {
    let r = SerializedFileReader::new(fs::File::open(path).unwrap()).unwrap();
    let meta = r.metadata();
    let schema = meta.file_metadata().schema_descr();
    let header = schema.columns().iter().map(|c| c.name().to_string()).collect();
    let types = schema
        .columns()
        .iter()
        .map(|c| (c.physical_type(), c.logical_type_ref().cloned()))
        .collect();
    let metadata = meta
        .file_metadata()
        .key_value_metadata()
        .into_iter()
        .flatten()
        .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
        .collect();
    let rows = r
        .get_row_iter(None)
        .unwrap()
        .map(|row| row.unwrap().get_column_iter().map(|(_, f)| f.clone()).collect())
        .collect();
    Read { header, types, rows, metadata }
}

fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r.records().map(|x| x.unwrap().iter().map(String::from).collect()).collect();
    (header, rows)
}

/// Every cell of the Parquet file equals the CSV's: an empty cell is a null, a number the same
/// f64 bits (NaN a NaN), an integer, a boolean or a string the same text.
fn assert_same_values(pq: &Read, csv: &Path) {
    let (header, rows) = csv_rows(csv);
    assert_eq!(pq.header, header);
    assert_eq!(pq.rows.len(), rows.len());
    for (i, (p, c)) in pq.rows.iter().zip(&rows).enumerate() {
        for (k, (f, cell)) in p.iter().zip(c).enumerate() {
            let at = format!("row {i}, column {}: {f:?} against `{cell}`", header[k]);
            match f {
                Field::Null => assert!(cell.is_empty(), "{at}"),
                Field::Double(x) => {
                    let want: f64 = cell.parse().unwrap();
                    assert!(x.to_bits() == want.to_bits() || (x.is_nan() && want.is_nan()), "{at}");
                }
                Field::Long(v) => assert_eq!(v.to_string(), *cell, "{at}"),
                Field::Bool(b) => assert_eq!(b.to_string(), *cell, "{at}"),
                Field::Str(s) => assert_eq!(s, cell, "{at}"),
                other => panic!("{at}: unexpected {other:?}"),
            }
        }
    }
}

#[test]
fn a_parquet_scan_holds_the_csv_values_typed_with_its_grid() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), SMALL).unwrap();
    run(d, &["scan", "--grid", "g.toml", "--out", "a.csv", "--backend", "cpu", "--quiet"]);
    run(d, &["scan", "--grid", "g.toml", "--out", "a.parquet", "--backend", "cpu", "--quiet"]);
    // --format names it without the extension; the same bytes.
    run(d, &["scan", "--grid", "g.toml", "--format", "parquet", "--backend", "cpu", "--quiet"]);
    assert_eq!(fs::read(d.join("a.parquet")).unwrap(), fs::read(d.join("g.parquet")).unwrap());
    let pq = read(&d.join("a.parquet"));
    assert_same_values(&pq, &d.join("a.csv"));
    let kind = |name: &str| pq.types[pq.header.iter().position(|h| h == name).unwrap()].clone();
    assert_eq!(kind("lambda"), (Physical::DOUBLE, None));
    assert_eq!(kind("transient_periods_used"), (Physical::INT64, None));
    assert_eq!(kind("settled"), (Physical::BOOLEAN, None));
    for name in ["class", "pattern", "status", "floquet_kind"] {
        assert_eq!(kind(name), (Physical::BYTE_ARRAY, Some(LogicalType::String)), "{name}");
    }
    // Both classes are there, as strings.
    let class = pq.header.iter().position(|h| h == "class").unwrap();
    let classes: std::collections::BTreeSet<String> =
        pq.rows.iter().map(|r| r[class].to_string()).collect();
    assert!(classes.len() >= 2, "{classes:?}");
    // The metadata: the resolved grid (the same grid again) and the manifest's record.
    let meta: std::collections::HashMap<_, _> = pq.metadata.iter().cloned().collect();
    let grid = gyroscan::grid::Grid::from_toml(&meta["gyroscan.grid_toml"]).unwrap();
    let again = gyroscan::grid::Grid::from_toml(SMALL).unwrap();
    assert_eq!(grid.resolved_toml(), again.resolved_toml());
    let record: serde_json::Value = serde_json::from_str(&meta["gyroscan.record"]).unwrap();
    assert_eq!(record["points"], 18);
    assert_eq!(record["backend"]["kind"], "cpu");
    // The manifest names the Parquet file, its format and its checksum.
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("a.json")).unwrap()).unwrap();
    assert_eq!(m["format"], "parquet");
    assert_eq!(
        m["csv_sha256"].as_str().unwrap(),
        gyroscan::output::scan::file_sha256(&d.join("a.parquet")).unwrap()
    );
    // Nothing left beside it: no partial CSV.
    assert!(!d.join(".a.parquet.partial").exists());
    // Contradicting flags are refused before any work.
    let o = gyroscan(d, &["scan", "--grid", "g.toml", "--format", "csv", "--out", "b.parquet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--format csv but --out b.parquet"), "{}", stderr(&o));
    assert!(!d.join("b.parquet").exists() && !d.join("b.json").exists());
}

#[test]
fn parquet_bytes_depend_on_the_rows_only_and_shards_merge_to_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), SMALL).unwrap();
    let cpu = ["--backend", "cpu", "--quiet"];
    let scan = |out: &str, more: &[&str]| {
        let mut args = vec!["scan", "--grid", "g.toml", "--out", out];
        args.extend(more);
        args.extend(cpu);
        run(d, &args);
    };
    scan("whole.parquet", &[]);
    scan("chunked.parquet", &["--chunk-points", "5", "--threads", "1"]);
    let whole = fs::read(d.join("whole.parquet")).unwrap();
    assert_eq!(whole, fs::read(d.join("chunked.parquet")).unwrap());
    for i in 0..3 {
        scan(&format!("s{i}.parquet"), &["--shard", &format!("{i}/3")]);
    }
    run(d, &["merge", "s2.parquet", "s0.parquet", "s1.parquet", "--out", "merged.parquet", "-q"]);
    assert_eq!(whole, fs::read(d.join("merged.parquet")).unwrap());
    // Parquet shards merged into a CSV: the CSV scan's bytes.
    scan("whole.csv", &[]);
    run(d, &["merge", "s0.parquet", "s1.parquet", "s2.parquet", "--out", "merged.csv", "-q"]);
    assert_eq!(fs::read(d.join("whole.csv")).unwrap(), fs::read(d.join("merged.csv")).unwrap());
}

#[test]
fn row_groups_hold_65536_rows() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[axes]\nA_d = { from = 1e-4, to = 2e-3, steps = 257 }\n\
                lambda = { from = -0.9, to = -0.86, steps = 256 }\n\
                [integration]\nsteps_per_period = 16\ntransient_periods = 0\nmeasure_periods = 2\nfloquet = false\n";
    fs::write(d.join("big.toml"), grid).unwrap();
    run(d, &["scan", "--grid", "big.toml", "--out", "big.parquet", "--backend", "cpu", "-q"]);
    let r = SerializedFileReader::new(fs::File::open(d.join("big.parquet")).unwrap()).unwrap();
    let groups: Vec<i64> = r.metadata().row_groups().iter().map(|g| g.num_rows()).collect();
    assert_eq!(groups, [65_536, 257 * 256 - 65_536]);
}

#[test]
fn every_table_command_writes_parquet_and_plot_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    for g in ["fig7.toml", "fig4.toml", "fig15.toml"] {
        fs::copy(examples.join(g), d.join(g)).unwrap();
    }
    fs::write(d.join("g.toml"), SMALL).unwrap();
    let cpu = ["--backend", "cpu", "--quiet"];
    let both = |args: &[&str], stem: &str| {
        for ext in ["csv", "parquet"] {
            let out = format!("{stem}.{ext}");
            let mut a = args.to_vec();
            a.extend(["--out", &out]);
            if !a.contains(&"equilibria") {
                a.extend(cpu);
            }
            run(d, &a);
        }
        let pq = read(&d.join(format!("{stem}.parquet")));
        let (header, rows) = csv_rows(&d.join(format!("{stem}.csv")));
        assert_eq!(pq.header, header, "{stem}");
        assert_eq!(pq.rows.len(), rows.len(), "{stem}");
        assert!(!rows.is_empty(), "{stem}");
        for (p, c) in pq.rows.iter().zip(&rows) {
            for (f, cell) in p.iter().zip(c) {
                let same = match f {
                    Field::Null => cell.is_empty(),
                    Field::Double(x) => {
                        let want: f64 = cell.parse().unwrap();
                        x.to_bits() == want.to_bits() || (x.is_nan() && want.is_nan())
                    }
                    Field::Long(v) => v.to_string() == *cell,
                    Field::Bool(b) => b.to_string() == *cell,
                    Field::Str(s) => s == cell,
                    _ => false,
                };
                assert!(same, "{stem}: {f:?} against `{cell}`");
            }
        }
        assert!(pq.metadata.iter().any(|(k, _)| k == "gyroscan.record"), "{stem}");
    };
    both(&["boundary", "--grid", "fig7.toml", "--along", "lambda"], "b");
    both(&["continue", "--grid", "fig4.toml", "--along", "lambda"], "c");
    both(&["response", "--grid", "fig15.toml"], "r");
    both(&["equilibria", "--lambda", "-1.2"], "e");
    let o = gyroscan(d, &["equilibria", "--format", "parquet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--out FILE.parquet"), "{}", stderr(&o));

    // `plot` draws a Parquet scan as it draws its CSV: the same picture.
    run(d, &["scan", "--grid", "g.toml", "--out", "m.csv", "--backend", "cpu", "-q"]);
    run(d, &["scan", "--grid", "g.toml", "--out", "m.parquet", "--backend", "cpu", "-q"]);
    for src in ["m.csv", "m.parquet"] {
        let out = format!("{src}.svg");
        run(
            d,
            &["plot", src, "--x", "lambda", "--y", "A_d", "--z", "sync_error", "--out", &out, "-q"],
        );
    }
    assert_eq!(fs::read(d.join("m.csv.svg")).unwrap(), fs::read(d.join("m.parquet.svg")).unwrap());
    // And a boundary in Parquet over it.
    run(
        d,
        &[
            "plot",
            "m.parquet",
            "--x",
            "lambda",
            "--y",
            "A_d",
            "--z",
            "class",
            "--boundary",
            "b.parquet",
            "--out",
            "mb.png",
            "-q",
        ],
    );
}

/// pyarrow (CI installs it; elsewhere the check is skipped with a reason unless
/// GYROSCAN_REQUIRE_TOOLS=1) reads the file as pandas users will: same values as the CSV.
#[test]
fn pyarrow_reads_the_csv_values() {
    let has = std::process::Command::new("python3")
        .args(["-c", "import pyarrow.parquet"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        if std::env::var("GYROSCAN_REQUIRE_TOOLS").as_deref() == Ok("1") {
            panic!(
                "GYROSCAN_REQUIRE_TOOLS=1 but python3 cannot import pyarrow (pip install pyarrow)"
            );
        }
        eprintln!(
            "skipping the pyarrow check: python3 cannot import pyarrow (pip install pyarrow)"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("g.toml"), SMALL).unwrap();
    run(d, &["scan", "--grid", "g.toml", "--out", "a.csv", "--backend", "cpu", "--quiet"]);
    run(d, &["scan", "--grid", "g.toml", "--out", "a.parquet", "--backend", "cpu", "--quiet"]);
    let script = r#"
import csv, math, struct, sys
import pyarrow.parquet as pq
t = pq.read_table("a.parquet")
rows = list(csv.reader(open("a.csv")))
header, rows = rows[0], rows[1:]
assert t.column_names == header, (t.column_names, header)
assert t.num_rows == len(rows)
bits = lambda x: struct.pack("<d", x)
for k, name in enumerate(header):
    col = t.column(name).to_pylist()
    for i, (v, c) in enumerate(zip(col, (r[k] for r in rows))):
        where = f"{name}[{i}]: {v!r} against {c!r}"
        if v is None:
            assert c == "", where
        elif isinstance(v, bool):
            assert str(v).lower() == c, where
        elif isinstance(v, int):
            assert str(v) == c, where
        elif isinstance(v, float):
            w = float(c)
            assert bits(v) == bits(w) or (math.isnan(v) and math.isnan(w)), where
        else:
            assert v == c, where
print("ok", t.num_rows, len(header), pq.read_metadata("a.parquet").metadata[b"gyroscan.grid_toml"][:7])
"#;
    let o =
        std::process::Command::new("python3").current_dir(d).args(["-c", script]).output().unwrap();
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.starts_with("ok 18 "), "{out}");
}

#[test]
fn a_refined_map_and_its_edge_write_parquet() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let grid = "[axes]\nA_d = { from = 1.0e-4, to = 2.0e-3, steps = 5 }\n\
                lambda = { from = -0.90, to = -0.86, steps = 5 }\n\
                [integration]\ntransient_periods = 600\nmeasure_periods = 40\n[refine]\nlevels = 2\n";
    fs::write(d.join("r.toml"), grid).unwrap();
    run(d, &["scan", "--grid", "r.toml", "--out", "r.csv", "--backend", "cpu", "-q"]);
    run(d, &["scan", "--grid", "r.toml", "--out", "r.parquet", "--backend", "cpu", "-q"]);
    assert_same_values(&read(&d.join("r.parquet")), &d.join("r.csv"));
    let edge = read(&d.join("r.edge.parquet"));
    assert_same_values(&edge, &d.join("r.edge.csv"));
    assert!(!edge.rows.is_empty());
    let pq = read(&d.join("r.parquet"));
    let kind = |name: &str| pq.types[pq.header.iter().position(|h| h == name).unwrap()].0;
    assert_eq!(kind("level"), Physical::INT64);
    assert_eq!(kind("i_lambda"), Physical::INT64);
}
