//! `gyroscan scan`: a grid (or the grid of a manifest) into its CSV, heatmaps, picture and
//! manifest.

use std::path::Path;

use super::progress::Progress;
use super::{check_outputs, default_out, flags, read_grid, ScanArgs};
use crate::atomic::same_file;
use crate::engine::backend::{Device, Integrator};
use crate::error::Error;
use crate::grid::Grid;
use crate::output::csv::HeatmapCsv;
use crate::output::manifest::{Manifest, ManifestFile};
use crate::output::picture::{self, write_picture, PlotSpec};
use crate::output::scan::{Resume, Shard};
use crate::output::slice::{axis_cells, GridSlice, Where};
use crate::output::{write_all, Format, Output};
use crate::physics::plan::{ring_steps, Sweep};

pub fn run(args: ScanArgs) -> Result<(), Error> {
    let (name, grid) = match &args.manifest {
        Some(m) => read_manifest(m)?,
        None => read_grid(args.grid.as_deref())?,
    };
    let (format, out) = args.format.resolve(args.out.as_deref(), |ext| match &args.manifest {
        Some(m) => m.with_extension(format!("rerun.{ext}")),
        None => default_out(args.grid.as_deref(), &format!(".{ext}")),
    })?;
    let manifest_path = super::record_path(&out)?;
    for input in args.grid.iter().chain(&args.manifest) {
        if same_file(input, &out) || same_file(input, &manifest_path) {
            return Err(Error::Usage(format!(
                "--out {} would overwrite the input {}; choose another output path",
                out.display(),
                input.display()
            )));
        }
    }
    if grid.refine.is_some() {
        return run_refined(&args, (&name, &grid), (format, &out), &manifest_path);
    }
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    if shard.count > 1 && grid.plan.sweep != Sweep::None {
        return Err(Error::Usage(
            "--shard: a sweep continues along whole rows of the grid and cannot be sharded; run it whole".into(),
        ));
    }
    if shard.count > 1 && !args.heatmap.is_empty() {
        return Err(Error::Usage(
            "--heatmap needs the whole grid: drop it from the shards (merge them first)".into(),
        ));
    }
    if !args.wheres.is_empty() && args.heatmap.is_empty() && !args.png {
        return Err(Error::Usage(
            "--where chooses what --heatmap and --png show: give one of them".into(),
        ));
    }
    let slice = super::slice(&grid, &args.wheres)?;
    let picture = match args.png {
        true if shard.count > 1 => {
            return Err(Error::Usage("--png needs the whole grid: drop it from the shards".into()))
        }
        true => Some((class_map(&grid, &slice, &args.wheres)?, out.with_extension("png"))),
        false => None,
    };
    let mut outputs: Vec<Box<dyn Output>> = Vec::new();
    for z in &args.heatmap {
        let heatmaps = HeatmapCsv::for_slice(&out, &grid, z, &slice).map_err(|e| match e {
            Error::Usage(m) => Error::Usage(format!("--heatmap {z}: {m}")),
            e => e,
        })?;
        outputs.extend(heatmaps.into_iter().map(|h| Box::new(h) as Box<dyn Output>));
    }
    let mut paths: Vec<&Path> = outputs.iter().map(|o| o.path()).collect();
    paths.push(&out);
    paths.push(&manifest_path);
    if let Some((_, p)) = &picture {
        paths.push(p);
    }
    check_outputs(&paths)?;
    if args.resume && finished(&grid, shard, &out, &manifest_path, &paths, args.quiet) {
        return Ok(());
    }
    let backend = args.device.open(&grid, args.quiet)?;

    let range = shard.range(grid.len());
    let points = range.len();
    let steps = ring_steps(&grid.plan, points);
    let part = if shard.count > 1 {
        format!(" (shard {shard}: points {}..{} of {})", range.start, range.end, grid.len())
    } else {
        String::new()
    };
    let on = crate::engine::evaluate::describe(backend.as_ref(), &grid);
    if !args.quiet {
        for n in &slice.notes {
            eprintln!("gyroscan: --where {n}");
        }
        eprintln!(
            "gyroscan: grid {name}: {points} points{part}, N = {}, {steps:.3e} ring-steps, on {on}",
            ring_sizes(&grid),
        );
    }
    let device = backend.device();
    let (seconds, rate, how) = estimate(backend.as_ref(), &grid, points)?;
    if seconds > crate::output::scan::MAX_SECONDS && !args.force {
        return Err(Error::Usage(format!(
            "grid {name}: {points} points, {steps:.2e} ring-steps of N <= {}, {} on {on} \
             (at a {how} {rate:.0e} gyroscope-steps/s) and {} MB of memory at most: more than a \
             day; shrink the grid or pass --force",
            grid.max_n(),
            crate::output::scan::duration(seconds),
            crate::output::scan::MEMORY_BOUND_MB,
        )));
    }
    if !args.quiet {
        eprintln!(
            "gyroscan: estimate: {} on {on} (at a {how} {rate:.0e} gyroscope-steps/s)",
            crate::output::scan::duration(seconds)
        );
    }
    let chunk =
        crate::output::scan::chunk_points(&grid, &device, args.chunk_points.map(|k| k as usize));
    let mut progress = Progress::new(points, args.quiet, args.progress_interval);
    let partial = crate::output::scan::partial_path(&out);
    let mut report =
        |done: usize, total: usize, rate: f64| progress.report(done, total, rate, &partial);
    let resume = Resume { on: args.resume, allow_mixed: args.allow_mixed };
    let outcome =
        crate::output::scan::run(&grid, backend.as_ref(), shard, &out, resume, chunk, &mut report)
            .map_err(super::flags)?;
    progress.finish();
    if !args.quiet {
        for w in backend.warnings() {
            eprintln!("gyroscan: warning: {w}");
        }
    }
    // The rows are in the partial CSV: renamed onto a CSV --out, read for the heatmaps and the
    // picture, and converted at the end for a Parquet one.
    let rows = match format {
        Format::Csv => {
            crate::output::scan::finish(&out)?;
            out.clone()
        }
        Format::Parquet => partial.clone(),
    };
    if let Some((spec, path)) = &picture {
        write_picture(path, |tmp| {
            let names = picture::columns_of(&rows, spec)?;
            let table = crate::output::csv::read_columns(&rows, &names)
                .map_err(|e| Error::Backend(format!("cannot read back {}: {e}", rows.display())))?;
            picture::render_table(&table, &out, spec, tmp).map(|_| ())
        })?;
    }
    // Read back once: the heatmaps' columns and those that find the unsettled points.
    let mut wanted = args.heatmap.clone();
    for c in crate::output::scan::Unsettled::columns(&grid) {
        if !wanted.contains(&c) {
            wanted.push(c);
        }
    }
    let read_back = |e: String| Error::Backend(format!("cannot read back {}: {e}", rows.display()));
    let table = crate::output::csv::read_columns(&rows, &wanted).map_err(read_back)?;
    let written: Vec<String> = picture
        .iter()
        .map(|(_, p)| p.display().to_string())
        .chain(outputs.iter().map(|o| o.path().display().to_string()))
        .collect();
    let unsettled = crate::output::scan::Unsettled::of_table(&grid, &table).map_err(read_back)?;
    let mut manifest = outcome.manifest(&name, &grid, shard, backend.as_ref(), written);
    manifest.unsettled = unsettled.count;
    manifest.settled_by = unsettled.settled_by;
    let warning = unsettled.warning(&grid.plan);
    manifest.settle_warning = warning.clone();
    if format == Format::Parquet {
        crate::output::scan::finish_parquet(&out, &mut manifest)?;
    }
    outputs.push(Box::new(ManifestFile { path: manifest_path, manifest }));
    write_all(&outputs, &grid, &table)?;
    if format == Format::Parquet {
        crate::output::scan::drop_partial(&out);
    }
    if !args.quiet {
        let resumed = match outcome.resumed_rows {
            0 => String::new(),
            k => format!(", {k} rows kept from the unfinished run"),
        };
        eprintln!(
            "gyroscan: {points} points in {:.2} s ({:.3e} ring-steps/s), {} diverged, {} unsettled{}{resumed}",
            outcome.seconds,
            outcome.ring_steps / outcome.seconds.max(1e-9),
            outcome.diverged,
            unsettled.count,
            match unsettled.settled_by {
                Some(c) => format!(", {} by Newton, {} integrated", c.shoot, c.integrate),
                None => String::new(),
            }
        );
        if let Some(w) = &warning {
            eprintln!("gyroscan: warning: {w}");
        }
        eprintln!("gyroscan: wrote {}", out.display());
        if let Some((_, p)) = &picture {
            eprintln!("gyroscan: wrote {}", p.display());
        }
        for o in &outputs {
            eprintln!("gyroscan: wrote {}", o.path().display());
        }
    }
    Ok(())
}

/// `--resume` of a scan that has no partial file left: whether it finished already, that is
/// its manifest at `record` is of this grid and shard, its CSV `out` still has the checksum the
/// manifest recorded, and every output asked for now (`paths`) is there. Says which on stderr
/// (unless `quiet`): nothing to do, or why it is computed again.
fn finished(
    grid: &Grid,
    shard: Shard,
    out: &Path,
    record: &Path,
    paths: &[&Path],
    quiet: bool,
) -> bool {
    if crate::output::scan::partial_path(out).exists() || !out.exists() {
        return false;
    }
    let say = |why: String| {
        if !quiet {
            eprintln!("gyroscan: --resume: {why}; computing the scan again");
        }
        false
    };
    let Ok(m) = Manifest::read(record) else {
        return say(format!("{} has no readable manifest at {}", out.display(), record.display()));
    };
    if m.grid_sha256 != crate::output::scan::fingerprint(grid)
        || (m.shard.index, m.shard.count) != (shard.index, shard.count)
    {
        return say(format!("{} was written for another grid or shard", out.display()));
    }
    match crate::output::scan::file_sha256(out) {
        Ok(sha) if sha == m.csv_sha256 => {}
        _ => {
            return say(format!(
                "{} does not match the SHA-256 its manifest recorded",
                out.display()
            ))
        }
    }
    if let Some(p) = paths.iter().find(|p| !p.exists()) {
        return say(format!("{} is not there yet", p.display()));
    }
    if !quiet {
        eprintln!(
            "gyroscan: --resume: {} is finished (its SHA-256 matches {}); nothing to do",
            out.display(),
            record.display()
        );
    }
    true
}

/// The grid recorded in a scan manifest.
fn read_manifest(path: &Path) -> Result<(String, Grid), Error> {
    let name = path.display().to_string();
    let manifest =
        Manifest::read(path).map_err(|e| Error::Usage(format!("manifest {name}: {e}")))?;
    let grid = Grid::from_toml(&manifest.grid_toml)
        .map_err(|source| Error::Grid { path: format!("{name} (grid_toml)"), source })?;
    Ok((name, grid))
}

/// The map `scan --png` draws: `class` over the first two axes the slice leaves free (the
/// first one vertical), one panel per value of a third, the axes `wheres` fix held at their
/// values.
fn class_map(grid: &Grid, slice: &GridSlice, wheres: &[Where]) -> Result<PlotSpec, Error> {
    let key = |k: usize| grid.axes[k].param.key().to_string();
    match slice.free[..] {
        // A third free axis: one panel per value (small multiples).
        [y, x] | [y, x, _] => Ok(PlotSpec {
            x: key(x),
            y: key(y),
            z: "class".to_string(),
            log: false,
            boundary: None,
            wheres: wheres.to_vec(),
            model: Some(crate::output::manifest::fixed_of_grid(grid)),
            ..PlotSpec::default()
        }),
        [_, _, _, k, ..] => {
            let values = axis_cells(grid, k);
            Err(flags(Error::NeedsWhere { what: "--png".into(), axis: key(k), values }))
        }
        _ => Err(Error::Usage(format!(
            "--png draws a map over two axes; this {} sweeps {} (use `gyroscan plot` on the CSV)",
            if slice.fixed.is_empty() { "grid" } else { "slice" },
            slice.free.len()
        ))),
    }
}

/// The time `points` of `grid` take on `backend`: (seconds, gyroscope-steps/s, how that rate
/// was found). On a GPU it is measured, on the bench workload (1024 rings, 20 periods) with
/// the grid's largest ring, which also compiles the shader the scan then uses; on the CPU, and
/// for noisy rings, it is the rough rate of [`crate::output::scan::estimate`] (docs/performance.md), and
/// so it is while the tests inject GPU faults (`GYROSCAN_INJECT_GPU_FAULT` counts the device's
/// read-backs, which a measuring run would take its share of).
fn estimate(
    backend: &dyn Integrator,
    grid: &Grid,
    points: usize,
) -> Result<(f64, f64, &'static str), Error> {
    let device = backend.device();
    let faults = std::env::var_os("GYROSCAN_INJECT_GPU_FAULT").is_some();
    if matches!(device, Device::Gpu(..)) && !grid.has_noise() && !faults {
        let n = grid.max_n();
        let rate = crate::engine::bench::calibrate(backend, n, false)? * n as f64;
        let gyroscope_steps = ring_steps(&grid.plan, points) * n as f64;
        return Ok((gyroscope_steps / rate, rate, "measured"));
    }
    let (seconds, rate) = crate::output::scan::estimate(grid, points, &device);
    Ok((seconds, rate, "rough"))
}

/// "3" or "3..8": the ring sizes of a grid.
fn ring_sizes(grid: &Grid) -> String {
    match grid.ring_sizes()[..] {
        [only] => only.to_string(),
        [small, .., big] => format!("{small}..{big}"),
        [] => unreachable!("a grid has at least one ring size"),
    }
}

/// `scan` of a grid with `[refine]`: the refined map's long CSV and its record.
fn run_refined(
    args: &ScanArgs,
    (name, grid): (&str, &Grid),
    (format, out): (Format, &Path),
    record: &Path,
) -> Result<(), Error> {
    let refused = [(args.shard.is_some(), "--shard")];
    if let Some((_, flag)) = refused.iter().find(|(on, _)| *on) {
        return Err(Error::Usage(format!(
            "{flag} does not work with [refine] yet: drop it (the refined map is written whole, as its long CSV)"
        )));
    }
    let (lattice, _) = crate::analyses::refine::check(grid)
        .map_err(|source| Error::Grid { path: name.to_string(), source })?;
    if !args.wheres.is_empty() && args.heatmap.is_empty() && !args.png {
        return Err(Error::Usage(
            "--where chooses what --heatmap and --png show: give one of them".into(),
        ));
    }
    // Heatmaps and the picture are of the finest lattice, each cell its owner's value.
    let fine_grid = Grid { axes: lattice.fine.clone(), refine: None, ..grid.clone() };
    let slice = super::slice(&fine_grid, &args.wheres)?;
    let picture = match args.png {
        true => Some((class_map(&fine_grid, &slice, &args.wheres)?, out.with_extension("png"))),
        false => None,
    };
    let mut heatmaps: Vec<Box<dyn Output>> = Vec::new();
    for z in &args.heatmap {
        let hs = HeatmapCsv::for_slice(out, &fine_grid, z, &slice).map_err(|e| match e {
            Error::Usage(m) => Error::Usage(format!("--heatmap {z}: {m}")),
            e => e,
        })?;
        heatmaps.extend(hs.into_iter().map(|h| Box::new(h) as Box<dyn Output>));
    }
    // The edge of the map: curves over two axes, a surface of triangles over three.
    let edge_path = Some(out.with_extension(format!("edge.{}", format.extension())));
    let mut paths: Vec<&Path> = heatmaps.iter().map(|o| o.path()).collect();
    paths.extend([out, record]);
    paths.extend(edge_path.as_deref());
    if let Some((_, p)) = &picture {
        paths.push(p);
    }
    check_outputs(&paths)?;
    let backend = args.device.open(grid, args.quiet)?;
    let finest: u64 = lattice.fine.iter().map(|a| a.steps as u64).product();
    if !args.quiet {
        eprintln!(
            "gyroscan: grid {name}: {} points at level 0, refined {} levels ({finest} points on the finest lattice), N = {}, on {}",
            grid.len(),
            grid.refine.as_ref().map_or(0, |r| r.levels),
            ring_sizes(grid),
            backend.describe()
        );
    }
    let start = std::time::Instant::now();
    // The cost estimate bounds the points a refinement may compute, as it bounds a scan.
    let (per_point, rate, how) = estimate(backend.as_ref(), grid, 1)?;
    if !args.quiet {
        eprintln!(
            "gyroscan: estimate: {} for level 0 on {} (at a {how} {rate:.0e} gyroscope-steps/s), {} more at most if every cell refined",
            crate::output::scan::duration(per_point * grid.len() as f64),
            backend.describe(),
            crate::output::scan::duration(per_point * (finest as f64 - grid.len() as f64).max(0.0)),
        );
    }
    let cost = (!args.force && per_point > 0.0).then(|| {
        let most = (crate::output::scan::MAX_SECONDS / per_point) as u64;
        let why = format!(
            "more than a day on {} at a rough {rate:.0e} gyroscope-steps/s ({most} points)",
            backend.describe()
        );
        (most, why)
    });
    // The rows of every chunk go to the partial CSV as they are computed: a killed run resumes
    // from them (`--resume`) to the same bytes.
    let partial = crate::output::scan::partial_path(out);
    let meta = crate::output::scan::partial_meta_path(out);
    let fingerprint = crate::output::manifest::sha256_hex(grid.resolved_toml().as_bytes());
    let mut recorded = serde_json::Value::Null;
    let resumed = match (partial.exists(), args.resume) {
        (true, false) => {
            return Err(Error::Usage(format!(
                "an unfinished refined scan of {} is at {}: pass --resume to finish it, or delete that file to start again",
                out.display(),
                partial.display()
            )))
        }
        (true, true) => {
            recorded = std::fs::read_to_string(&meta)
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or_default();
            if recorded["grid_sha256"].as_str() != Some(fingerprint.as_str()) {
                return Err(Error::Usage(format!(
                    "--resume: the unfinished scan at {} is of another grid (or its {} is missing): delete both to start again",
                    partial.display(),
                    meta.display()
                )));
            }
            read_rows(&partial)?
        }
        (false, _) => Vec::new(),
    };
    // What computed the rows so far: a resume on another backend, adapter or precision is
    // refused unless --allow-mixed, as for a scan.
    let source = crate::output::manifest::Source::of(&backend.device());
    let sources = crate::output::scan::go_on_with(
        &partial,
        crate::output::scan::sources_of(&recorded),
        resumed.len(),
        &source,
        args.allow_mixed,
    )
    .map_err(super::flags)?;
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| Error::Io { what: "cannot write", path: path.clone(), source }
    };
    let meta_record = serde_json::json!({
        "grid_sha256": fingerprint,
        "sources": crate::output::scan::sources_json(&sources),
    });
    std::fs::write(&meta, meta_record.to_string() + "\n").map_err(io(&meta))?;
    if resumed.is_empty() {
        let mut w = ::csv::Writer::from_path(&partial).map_err(|e| Error::Io {
            what: "cannot write",
            path: partial.clone(),
            source: e.into(),
        })?;
        w.write_record(crate::analyses::refine::header(grid))
            .and_then(|_| w.flush().map_err(Into::into))
            .map_err(|e| Error::Io {
                what: "cannot write",
                path: partial.clone(),
                source: e.into(),
            })?;
    } else if !args.quiet {
        eprintln!("gyroscan: {} rows kept from the unfinished run", resumed.len());
    }
    let mut append =
        std::fs::OpenOptions::new().append(true).open(&partial).map_err(io(&partial))?;
    // A line every --progress-interval (no bar: the points of the levels to come are not
    // known); signals stop the refinement once a chunk's rows are on disk.
    let mut stop = Progress::open_ended(args.quiet, args.progress_interval);
    let mut kept = resumed.len();
    let (first, level) =
        (kept, crate::analyses::refine::header(grid).iter().position(|h| h == "level"));
    let mut keep = |rows: &[Vec<String>]| -> Result<(), Error> {
        let mut w = ::csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        for r in rows {
            w.write_record(r).map_err(|e| Error::Backend(e.to_string()))?;
        }
        let bytes = w.into_inner().map_err(|e| Error::Backend(e.to_string()))?;
        use std::io::Write;
        append.write_all(&bytes).and_then(|_| append.sync_data()).map_err(io(&partial))?;
        kept += rows.len();
        let at =
            rows.last().zip(level).map_or(String::new(), |(r, k)| format!(" (level {})", r[k]));
        stop.say(|secs| {
            format!(
                "{kept} points of the refined map computed{at}, {:.3e} points/s",
                (kept - first) as f64 / secs.max(1e-9)
            )
        });
        stop.stopped(|| {
            format!(
                "{kept} points are finished in {}; run the same command with --resume to compute the rest",
                partial.display()
            )
        })
    };
    let within = crate::analyses::refine::Within {
        cost,
        chunk: args.chunk_points.map(|k| k as usize),
        resumed,
    };
    let refined = crate::analyses::refine::refine_within(backend.as_ref(), grid, within, &mut keep)
        .map_err(super::flags)?;
    if let (true, Some(s)) = (refined.points.is_empty(), &refined.stopped) {
        for p in [&partial, &meta] {
            let _ = std::fs::remove_file(p);
        }
        return Err(Error::Usage(format!("[refine] {s}")));
    }
    let table = refined.table();
    let mut provenance = crate::output::manifest::Provenance::of_grid("scan", name, grid, out, &[]);
    let evaluated = refined.points.len();
    provenance.notes = refined
        .per_level
        .iter()
        .enumerate()
        .map(|(l, k)| format!("level {l}: {k} points"))
        .collect();
    provenance.notes.push(format!(
        "{evaluated} points of the finest lattice's {finest} evaluated, {:.3e} ring-steps",
        ring_steps(&grid.plan, evaluated)
    ));
    if let Some(s) = &refined.stopped {
        provenance.notes.push(format!("stopped: {s}"));
    }
    for r in crate::output::scan::row_sources(&sources, evaluated) {
        provenance.notes.push(format!(
            "points {}..{} in the order computed on {} (resumed with --allow-mixed)",
            r.rows[0], r.rows[1], r.source
        ));
    }
    let edge = match lattice.refined.len() {
        2 => refined.edge_table(grid),
        _ => refined.surface_table(grid),
    };
    if let Some(e) = &edge {
        let d = lattice.refined.len();
        let pieces: std::collections::HashSet<&String> =
            e.rows.iter().map(|r| &r[r.len() - d - 1]).collect();
        provenance.notes.push(match d {
            2 => format!("edge: {} curves, {} points", pieces.len(), e.rows.len()),
            _ => format!("edge: a surface of {} triangles", pieces.len()),
        });
    }
    let outputs: Vec<Box<dyn Output>> = vec![
        format.long_table(out, provenance.metadata()),
        Box::new((record.to_path_buf(), provenance.clone())),
    ];
    write_all(&outputs, grid, &table)?;
    // The refined map is written: its unfinished run is no more.
    for p in [&partial, &meta] {
        let _ = std::fs::remove_file(p);
    }
    if let (Some(path), Some(e)) = (&edge_path, &edge) {
        write_all(&[format.long_table(path, provenance.metadata())], grid, e)?;
    }
    if !heatmaps.is_empty() || picture.is_some() {
        let mut wanted = args.heatmap.clone();
        wanted.push("class".into());
        let (fine, fine_table) = refined.fine_table(grid, &wanted);
        write_all(&heatmaps, &fine, &fine_table)?;
        if let Some((spec, path)) = &picture {
            write_picture(path, |tmp| {
                picture::render_table(&fine_table, out, spec, tmp).map(|_| ())
            })?;
        }
    }
    if !args.quiet {
        for w in backend.warnings() {
            eprintln!("gyroscan: warning: {w}");
        }
        for n in &provenance.notes {
            eprintln!("  {n}");
        }
        eprintln!(
            "gyroscan: wrote {} and {} in {:.2} s",
            out.display(),
            record.display(),
            start.elapsed().as_secs_f64()
        );
    }
    if let Some(s) = refined.stopped {
        return Err(Error::Usage(format!("[refine] {s}")));
    }
    Ok(())
}

/// The rows of a partial refined CSV (its header left out); a last line cut short by a kill is
/// dropped.
fn read_rows(path: &Path) -> Result<Vec<Vec<String>>, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        what: "cannot read",
        path: path.to_path_buf(),
        source,
    })?;
    let whole = match text.rfind('\n') {
        Some(k) => &text[..=k],
        None => "",
    };
    let mut r = ::csv::Reader::from_reader(whole.as_bytes());
    let width = r.headers().map(|h| h.len()).unwrap_or(0);
    Ok(r.records()
        .filter_map(|x| x.ok())
        .filter(|x| x.len() == width)
        .map(|x| x.iter().map(String::from).collect())
        .collect())
}
