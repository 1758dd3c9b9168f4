//! `gyroscan merge`: the CSVs of `scan --shard i/n` runs joined into the CSV of the whole grid,
//! byte for byte what one unsharded scan writes, after checking that every shard of one grid
//! is there exactly once and unchanged since its scan (its manifest's checksum). The CSV and
//! its manifest are written together ([`atomic::Staged`]): both or neither.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use crate::atomic::{self, same_file};
use crate::error::Error;
use crate::output::manifest::Manifest;
use crate::output::parquet::{is_parquet, write_rows, Reader};
use crate::output::scan::{file_sha256, Unsettled};
use crate::output::Format;

/// One shard's CSV and its manifest.
struct Part {
    csv: PathBuf,
    manifest: Manifest,
}

fn read_part(csv: &Path) -> Result<Part, Error> {
    let mpath = Manifest::path_for(csv);
    let bad = |what: String| Error::Usage(format!("merge: {}: {what}", csv.display()));
    if !mpath.exists() {
        return Err(bad(format!(
            "cannot read its manifest {}; merge needs the manifest beside every shard",
            mpath.display()
        )));
    }
    let manifest = Manifest::read(&mpath)
        .map_err(|e| bad(format!("its manifest {}: {e}", mpath.display())))?;
    let have = file_sha256(csv).map_err(|e| bad(format!("cannot read it ({e})")))?;
    if manifest.csv_sha256 != have {
        return Err(bad("its contents differ from the checksum in its manifest (changed or incomplete since its scan)".into()));
    }
    Ok(Part { csv: csv.to_path_buf(), manifest })
}

/// What [`merge`] wrote.
pub struct Merged {
    pub shards: usize,
    pub points: usize,
    /// The merged manifest's path (beside the CSV).
    pub manifest: PathBuf,
}

/// The first characters of a checksum, for messages.
fn short(sha: &str) -> String {
    sha.chars().take(12).collect()
}

/// Merge `shards` (CSV or Parquet, each with its manifest) into `out` in `format`, and its
/// manifest.
pub fn merge(shards: &[PathBuf], out: &Path, format: Format) -> Result<Merged, Error> {
    let usage = |m: String| Error::Usage(format!("merge: {m}"));
    if let Some(s) = shards.iter().find(|s| same_file(s, out)) {
        return Err(usage(format!(
            "the output {} is the shard {}; choose another path",
            out.display(),
            s.display()
        )));
    }
    let mut parts = shards.iter().map(|p| read_part(p)).collect::<Result<Vec<_>, _>>()?;
    parts.sort_by_key(|p| p.manifest.shard.index);
    let first = &parts[0];
    for p in &parts[1..] {
        if p.manifest.grid_sha256 != first.manifest.grid_sha256 {
            return Err(usage(format!(
                "{} is a shard of another grid than {} (grid_sha256 {}… against {}…)",
                p.csv.display(),
                first.csv.display(),
                short(&p.manifest.grid_sha256),
                short(&first.manifest.grid_sha256)
            )));
        }
        if p.manifest.shard.count != first.manifest.shard.count {
            return Err(usage(format!(
                "{} is one of {} shards, {} one of {}",
                p.csv.display(),
                p.manifest.shard.count,
                first.csv.display(),
                first.manifest.shard.count
            )));
        }
    }
    for w in parts.windows(2) {
        if w[0].manifest.shard.index == w[1].manifest.shard.index {
            return Err(usage(format!(
                "shard {}/{} is given twice: {} and {}",
                w[0].manifest.shard.index,
                w[0].manifest.shard.count,
                w[0].csv.display(),
                w[1].csv.display()
            )));
        }
    }
    let count = first.manifest.shard.count;
    let missing: Vec<String> = (0..count)
        .filter(|i| !parts.iter().any(|p| p.manifest.shard.index == *i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(usage(format!(
            "shard {} missing: every shard 0..{count} is needed",
            missing.join(", ")
        )));
    }
    atomic::check_writable(out)?;

    let io =
        |path: &Path, e| Error::Io { what: "cannot read", path: path.to_path_buf(), source: e };
    let mut staged = atomic::Staged::new();
    let mut refused = None;
    let records: Vec<(PathBuf, Manifest)> =
        parts.iter().map(|p| (p.csv.clone(), p.manifest.clone())).collect();
    let mut manifest = Manifest::merged(&records, out, String::new());
    manifest.format = format.extension().into();
    let all_csv = parts.iter().all(|p| !is_parquet(&p.csv));
    let written = match (format, all_csv) {
        // CSV shards into a CSV: their bytes after the header, copied.
        (Format::Csv, true) => staged.write(out, |w| copy_csv(&parts, w, &mut refused)),
        _ => {
            let metadata = manifest.metadata();
            staged.write(out, |w| {
                let (header, rows) = joined_rows(&parts, &mut refused)?;
                match format {
                    Format::Csv => {
                        let mut csv = ::csv::Writer::from_writer(w);
                        csv.write_record(&header)?;
                        for r in rows {
                            csv.write_record(r.map_err(std::io::Error::other)?)?;
                        }
                        csv.flush()
                    }
                    Format::Parquet => write_rows(&header, rows, &metadata, w),
                }
            })
        }
    };
    written.map_err(|e| match &refused {
        Some(csv) => usage(format!("{} has another header than the first shard", csv.display())),
        None => e,
    })?;
    manifest.csv_sha256 = file_sha256(&atomic::temp_path(out)).map_err(|e| io(out, e))?;
    // The settle warning of the whole grid, from the joined rows.
    if let Ok(grid) = crate::grid::Grid::from_toml(&manifest.grid_toml) {
        let (joined, columns) = (atomic::temp_path(out), Unsettled::columns(&grid));
        let u = crate::output::csv::read_columns(&joined, &columns)
            .and_then(|table| Unsettled::of_table(&grid, &table))
            .map_err(|e| Error::Backend(format!("cannot read back {}: {e}", out.display())))?;
        manifest.settle_warning = u.warning(&grid.plan);
        manifest.settled_by = u.settled_by;
    }
    let mpath = Manifest::path_for(out);
    staged.write(&mpath, |w| manifest.write_to(w))?;
    staged.commit()?;
    Ok(Merged { shards: count, points: manifest.points, manifest: mpath })
}

/// The CSV shards' header once and every row after it, byte for byte; `refused` names a shard
/// whose header differs.
fn copy_csv(
    parts: &[Part],
    w: &mut dyn std::io::Write,
    refused: &mut Option<PathBuf>,
) -> std::io::Result<()> {
    let mut header: Option<String> = None;
    for p in parts {
        let mut r = BufReader::new(std::fs::File::open(&p.csv)?);
        let mut line = String::new();
        r.read_line(&mut line)?;
        match &header {
            None => {
                w.write_all(line.as_bytes())?;
                header = Some(line);
            }
            Some(h) if *h != line => {
                *refused = Some(p.csv.clone());
                return Err(std::io::Error::other("another header"));
            }
            Some(_) => {}
        }
        std::io::copy(&mut r, w)?;
    }
    Ok(())
}

/// Rows of a table, one at a time.
type Rows = Box<dyn Iterator<Item = Result<Vec<String>, String>>>;

/// The shards' common header and their rows in order, each shard CSV or Parquet; `refused`
/// names a shard whose header differs.
fn joined_rows(
    parts: &[Part],
    refused: &mut Option<PathBuf>,
) -> std::io::Result<(Vec<String>, Rows)> {
    let mut header: Option<Vec<String>> = None;
    let mut all: Vec<Rows> = Vec::new();
    for p in parts {
        let (h, rows): (Vec<String>, Rows) = if is_parquet(&p.csv) {
            let r = Reader::open(&p.csv).map_err(std::io::Error::other)?;
            (r.header.clone(), Box::new(r))
        } else {
            let mut r = ::csv::Reader::from_path(&p.csv)?;
            let h = r.headers()?.iter().map(String::from).collect();
            let rows = r.into_records().map(|rec| {
                rec.map(|rec| rec.iter().map(String::from).collect()).map_err(|e| e.to_string())
            });
            (h, Box::new(rows))
        };
        match &header {
            None => header = Some(h),
            Some(first) if *first != h => {
                *refused = Some(p.csv.clone());
                return Err(std::io::Error::other("another header"));
            }
            Some(_) => {}
        }
        all.push(rows);
    }
    Ok((header.unwrap_or_default(), Box::new(all.into_iter().flatten())))
}
