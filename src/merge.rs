//! `gyroscan merge`: the CSVs of `scan --shard i/n` runs joined into the CSV of the whole grid,
//! byte for byte what one unsharded scan writes, after checking that every shard of one grid
//! is there exactly once and unchanged since its scan (its manifest's checksum). The CSV and
//! its manifest are written together ([`atomic::Staged`]): both or neither.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::output::atomic::{self, same_file};
use crate::output::manifest::Manifest;
use crate::scan::file_sha256;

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

/// Merge `shards` into `out` and its manifest.
pub fn merge(shards: &[PathBuf], out: &Path) -> Result<Merged, Error> {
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
    let mut header: Option<String> = None;
    let mut refused = None;
    staged
        .write(out, |w| {
            for p in &parts {
                let mut r = BufReader::new(std::fs::File::open(&p.csv)?);
                let mut line = String::new();
                r.read_line(&mut line)?;
                match &header {
                    None => {
                        w.write_all(line.as_bytes())?;
                        header = Some(line);
                    }
                    Some(h) if *h != line => {
                        refused = Some(p.csv.clone());
                        return Err(std::io::Error::other("another header"));
                    }
                    Some(_) => {}
                }
                std::io::copy(&mut r, w)?;
            }
            Ok(())
        })
        .map_err(|e| match &refused {
            Some(csv) => {
                usage(format!("{} has another header than the first shard", csv.display()))
            }
            None => e,
        })?;
    let sha = file_sha256(&atomic::temp_path(out)).map_err(|e| io(out, e))?;
    let records: Vec<(PathBuf, Manifest)> =
        parts.into_iter().map(|p| (p.csv, p.manifest)).collect();
    let mut manifest = Manifest::merged(&records, out, sha);
    // The settle warning of the whole grid, from the joined rows.
    if let Ok(grid) = crate::grid::Grid::from_toml(&manifest.grid_toml) {
        let u = crate::scan::Unsettled::of(&grid, &atomic::temp_path(out))
            .map_err(|e| Error::Backend(format!("cannot read back {}: {e}", out.display())))?;
        manifest.settle_warning = u.warning(&grid.plan);
    }
    let mpath = Manifest::path_for(out);
    staged.write(&mpath, |w| manifest.write_to(w))?;
    staged.commit()?;
    Ok(Merged { shards: count, points: manifest.points, manifest: mpath })
}
