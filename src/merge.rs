//! `gyroscan merge`: the CSVs of `scan --shard i/n` runs joined into the CSV of the whole grid,
//! byte for byte what one unsharded scan writes, after checking that every shard of one grid
//! is there exactly once and unchanged since its scan (its manifest's checksum).

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::output::manifest::Manifest;
use crate::scan::file_sha256;

/// One shard's CSV and what its manifest says of it.
struct Part {
    csv: PathBuf,
    manifest: serde_json::Value,
    grid: String,
    index: usize,
    count: usize,
    points: (usize, usize),
}

fn read_part(csv: &Path) -> Result<Part, Error> {
    let mpath = Manifest::path_for(csv);
    let bad = |what: String| Error::Usage(format!("merge: {}: {what}", csv.display()));
    let text = std::fs::read_to_string(&mpath).map_err(|e| {
        bad(format!(
            "cannot read its manifest {} ({e}); merge needs the manifest beside every shard",
            mpath.display()
        ))
    })?;
    let manifest: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| bad(format!("its manifest {} is not JSON ({e})", mpath.display())))?;
    let field = |v: &serde_json::Value, key: &str| -> Result<u64, Error> {
        v.as_u64().ok_or_else(|| {
            bad(format!("its manifest has no `{key}`; is it a shard of gyroscan scan?"))
        })
    };
    let shard = &manifest["shard"];
    let part = Part {
        csv: csv.to_path_buf(),
        grid: manifest["grid_sha256"]
            .as_str()
            .ok_or_else(|| bad("its manifest has no `grid_sha256`".into()))?
            .to_string(),
        index: field(&shard["index"], "shard.index")? as usize,
        count: field(&shard["count"], "shard.count")? as usize,
        points: (
            field(&shard["points"][0], "shard.points")? as usize,
            field(&shard["points"][1], "shard.points")? as usize,
        ),
        manifest,
    };
    let want = part.manifest["csv_sha256"].as_str().unwrap_or_default();
    let have = file_sha256(csv).map_err(|e| bad(format!("cannot read it ({e})")))?;
    if want != have {
        return Err(bad("its contents differ from the checksum in its manifest (changed or incomplete since its scan)".into()));
    }
    Ok(part)
}

/// Merge `shards` into `out` (and its manifest).
pub fn merge(shards: &[PathBuf], out: &Path, quiet: bool) -> Result<(), Error> {
    let usage = |m: String| Error::Usage(format!("merge: {m}"));
    if let Some(s) = shards.iter().find(|s| crate::cli::same_file(s, out)) {
        return Err(usage(format!(
            "--out {} is the shard {}; choose another path",
            out.display(),
            s.display()
        )));
    }
    let mut parts = shards.iter().map(|p| read_part(p)).collect::<Result<Vec<_>, _>>()?;
    parts.sort_by_key(|p| p.index);
    let first = &parts[0];
    for p in &parts[1..] {
        if p.grid != first.grid {
            return Err(usage(format!(
                "{} is a shard of another grid than {} (grid_sha256 {}… against {}…)",
                p.csv.display(),
                first.csv.display(),
                &p.grid[..12],
                &first.grid[..12]
            )));
        }
        if p.count != first.count {
            return Err(usage(format!(
                "{} is one of {} shards, {} one of {}",
                p.csv.display(),
                p.count,
                first.csv.display(),
                first.count
            )));
        }
    }
    for w in parts.windows(2) {
        if w[0].index == w[1].index {
            return Err(usage(format!(
                "shard {}/{} is given twice: {} and {}",
                w[0].index,
                w[0].count,
                w[0].csv.display(),
                w[1].csv.display()
            )));
        }
    }
    let count = first.count;
    let missing: Vec<String> = (0..count)
        .filter(|i| !parts.iter().any(|p| p.index == *i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(usage(format!(
            "shard {} missing: every shard 0..{count} is needed",
            missing.join(", ")
        )));
    }

    let tmp = crate::output::temp_path(out);
    let io =
        |path: &Path, e| Error::Io { what: "cannot write", path: path.to_path_buf(), source: e };
    let result = (|| -> Result<(), Error> {
        let file = std::fs::File::create(&tmp).map_err(|e| {
            Error::Usage(format!(
                "cannot write output {}: {e}; choose another --out",
                out.display()
            ))
        })?;
        let mut w = std::io::BufWriter::new(file);
        let mut header: Option<String> = None;
        for p in &parts {
            let f = std::fs::File::open(&p.csv).map_err(|e| io(&p.csv, e))?;
            let mut r = BufReader::new(f);
            let mut line = String::new();
            r.read_line(&mut line).map_err(|e| io(&p.csv, e))?;
            match &header {
                None => {
                    w.write_all(line.as_bytes()).map_err(|e| io(&tmp, e))?;
                    header = Some(line);
                }
                Some(h) if *h != line => {
                    return Err(usage(format!(
                        "{} has another header than the first shard",
                        p.csv.display()
                    )))
                }
                Some(_) => {}
            }
            std::io::copy(&mut r, &mut w).map_err(|e| io(&tmp, e))?;
        }
        w.flush().map_err(|e| io(&tmp, e))?;
        w.get_ref().sync_all().map_err(|e| io(&tmp, e))?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    let sha = file_sha256(&tmp).map_err(|e| io(&tmp, e))?;
    let points = parts.last().unwrap().points.1;
    let mut manifest = first.manifest.clone();
    manifest["shard"] = serde_json::json!({ "index": 0, "count": 1, "points": [0, points] });
    manifest["points"] = serde_json::json!(points);
    manifest["csv"] = serde_json::json!(out.display().to_string());
    manifest["csv_sha256"] = serde_json::json!(sha);
    manifest["outputs"] = serde_json::json!([out.display().to_string()]);
    manifest["diverged"] = serde_json::json!(parts
        .iter()
        .map(|p| p.manifest["diverged"].as_u64().unwrap_or(0))
        .sum::<u64>());
    manifest["merged_from"] =
        serde_json::json!(parts.iter().map(|p| p.csv.display().to_string()).collect::<Vec<_>>());
    for key in ["seconds", "ring_steps", "ring_steps_per_second", "resumed_rows", "backend"] {
        manifest[key] =
            serde_json::json!(parts.iter().map(|p| p.manifest[key].clone()).collect::<Vec<_>>());
    }
    let mpath = Manifest::path_for(out);
    let mtmp = crate::output::temp_path(&mpath);
    std::fs::write(&mtmp, serde_json::to_string_pretty(&manifest).unwrap() + "\n")
        .map_err(|e| io(&mtmp, e))?;
    std::fs::rename(&tmp, out).map_err(|e| io(out, e))?;
    std::fs::rename(&mtmp, &mpath).map_err(|e| io(&mpath, e))?;
    if !quiet {
        eprintln!(
            "gyroscan: merged {count} shards, {points} points: wrote {} and {}",
            out.display(),
            mpath.display()
        );
    }
    Ok(())
}
