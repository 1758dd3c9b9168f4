//! A scan from grid to files, safe to leave running: the points go to the backend in chunks,
//! and every finished chunk's rows are appended to a partial CSV and flushed to disk, so a
//! killed scan loses at most the chunk in flight and `--resume` finishes it without computing
//! a finished point twice. `--shard i/n` computes one contiguous 1/n of the grid; `gyroscan
//! merge` joins the shards. The final CSV appears only when complete (the partial file is
//! renamed onto it), then its heatmaps and its manifest.
//!
//! Files beside `OUT.csv` while a scan runs: `.OUT.csv.partial` (the CSV so far, header first)
//! and `.OUT.csv.partial.json` (what it belongs to: the grid's fingerprint and the shard).

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::engine::backend::{Device, Integrator};
use crate::error::{Error, Unfinished};
use crate::grid::Grid;
pub use crate::output::manifest::{file_sha256, fingerprint, sha256_hex};
use crate::output::manifest::{
    DeviceRecord, Manifest, RandomDraws, RowSource, ShardRecord, Source,
};
pub use crate::output::unsettled::Unsettled;
use crate::physics::observables::Status;
use crate::physics::plan::{ring_steps, Sweep};

/// `--shard i/n`: part `index` (0-based) of `count` contiguous parts of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Points `[index · len / count, (index + 1) · len / count)`.
    pub fn range(self, len: usize) -> std::ops::Range<usize> {
        let at = |k: usize| (k as u128 * len as u128 / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("`{s}`: write the shard as i/n with 0 <= i < n, e.g. 3/16");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) =
            (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

fn hidden(out: &Path, suffix: &str) -> PathBuf {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!(".{name}{suffix}"))
}

/// The partial CSV of a scan writing `out`.
pub fn partial_path(out: &Path) -> PathBuf {
    hidden(out, ".partial")
}

/// What the partial CSV belongs to.
pub fn partial_meta_path(out: &Path) -> PathBuf {
    hidden(out, ".partial.json")
}

/// Points per chunk: about [`CHUNK_WORK`] gyroscope-steps of work each (a few seconds on the
/// CPU; [`CHUNK_WORK_GPU`] on a hardware GPU), for the grid's largest ring, and at most
/// [`MAX_CHUNK_GYROSCOPES`] gyroscopes in memory (four times as many on a hardware GPU, so
/// that a chunk of small rings fills it: 2¹⁸ rings of 3), or `forced`. Work and memory grow
/// with N, so a chunk of large rings has fewer points.
pub fn chunk_points(grid: &Grid, device: &Device, forced: Option<usize>) -> usize {
    if let Some(k) = forced {
        return k.max(1);
    }
    let (target, room) = if device.is_hardware_gpu() {
        (CHUNK_WORK_GPU, 4 * MAX_CHUNK_GYROSCOPES)
    } else {
        (CHUNK_WORK, MAX_CHUNK_GYROSCOPES)
    };
    let n = grid.max_n().max(1);
    let per_point = (ring_steps(&grid.plan, 1) * n as f64).max(1.0);
    ((target / per_point) as usize).clamp(1, (room / n).max(1))
}

/// Gyroscope-steps per chunk on the CPU and software adapters (5e8 ring-steps of N = 3).
pub const CHUNK_WORK: f64 = 1.5e9;
/// Gyroscope-steps per chunk on a hardware GPU.
pub const CHUNK_WORK_GPU: f64 = 6e10;
/// Gyroscopes of a chunk in memory (2¹⁶ points of N = 3, about 1 kB of observables each),
/// what bounds a scan's memory on the CPU whatever the size of the grid.
pub const MAX_CHUNK_GYROSCOPES: usize = 3 << 16;
/// The largest automatic chunk of rings of 3 on the CPU.
pub const MAX_CHUNK_POINTS: usize = MAX_CHUNK_GYROSCOPES / 3;
/// The memory a scan stays within at the largest chunk, as docs/reliability.md measured it (358 MB peak
/// for a 10⁶-point N = 3 grid) with some room.
pub const MEMORY_BOUND_MB: u64 = 400;

/// Peak resident memory of this process (bytes), where the OS tells it (Linux: VmHWM).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuse scans estimated at more than this much work (seconds) unless `--force`.
pub const MAX_SECONDS: f64 = 86_400.0;

/// A rough estimate of a scan's time on `backend`: (seconds, the rate it assumes, in
/// gyroscope-steps per second). The rates are the lower ends of what docs/performance.md measured
/// on the 2-core development machine (CPU f64 lanes: 8e7 per thread, noisy 3e7; the scalar
/// path of noisy rings larger than the lanes: 4e6 per thread; lavapipe: 1e8 in all) and, for a
/// hardware GPU, an assumed 5e9 (not measured here).
pub fn estimate(grid: &Grid, points: usize, device: &Device) -> (f64, f64) {
    let gyro_steps = ring_steps(&grid.plan, points) * grid.max_n() as f64;
    let in_lanes = crate::engine::backend::lanes::has_kernel(grid.max_n());
    let rate = match device {
        Device::Cpu { threads } if grid.has_noise() && in_lanes => 3e7 * *threads as f64,
        Device::Cpu { threads } if grid.has_noise() => 4e6 * *threads as f64,
        Device::Cpu { threads } => 8e7 * *threads as f64,
        Device::Gpu(..) if !device.is_hardware_gpu() => 1e8,
        Device::Gpu(..) => 5e9,
    };
    (gyro_steps / rate, rate)
}

/// "about 3.2 h", "about 5 days", "under a second".
pub fn duration(seconds: f64) -> String {
    match seconds {
        s if s < 0.5 => "under a second".to_string(),
        s if s < 120.0 => format!("about {s:.0} s"),
        s if s < 7200.0 => format!("about {:.0} min", s / 60.0),
        s if s < 172_800.0 => format!("about {:.1} h", s / 3600.0),
        s => format!("about {:.0} days", s / 86_400.0),
    }
}

/// How a scan went.
pub struct Outcome {
    pub points: usize,
    /// Rows found finished in the partial file and not computed again.
    pub resumed_rows: usize,
    pub diverged: usize,
    /// Ring-steps computed by this process.
    pub ring_steps: f64,
    pub seconds: f64,
    /// The complete CSV's SHA-256.
    pub csv_sha256: String,
    /// Where the CSV goes, and the points per chunk it was computed in.
    pub csv: PathBuf,
    pub chunk_points: usize,
    /// The rows of each backend, when a resume mixed them (`--allow-mixed`); else empty.
    pub mixed: Vec<RowSource>,
}

/// How `run` treats a partial CSV beside its output.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Resume {
    /// Continue it (else its presence is an error).
    pub on: bool,
    /// Continue it even when its rows came from another backend, adapter or precision.
    pub allow_mixed: bool,
}

impl Outcome {
    /// The manifest of this finished scan of `shard` of `grid` (file name `name`) on
    /// `integrator`, which also wrote `outputs` beside the CSV.
    pub fn manifest(
        &self,
        name: &str,
        grid: &Grid,
        shard: Shard,
        integrator: &dyn Integrator,
        outputs: Vec<String>,
    ) -> Manifest {
        let range = shard.range(grid.len());
        Manifest {
            gyroscan: env!("CARGO_PKG_VERSION").into(),
            grid: name.into(),
            grid_toml: grid.resolved_toml(),
            grid_sha256: fingerprint(grid),
            shard: ShardRecord {
                index: shard.index,
                count: shard.count,
                points: [range.start, range.end],
            },
            points: self.points,
            n: grid.max_n(),
            diverged: self.diverged,
            unsettled: 0,
            settle_warning: None,
            settled_by: None,
            backend: DeviceRecord::from(&integrator.device()),
            sweep: grid.plan.sweep.name().into(),
            seed: grid.plan.seed,
            realizations: grid.plan.realizations,
            random_draws: RandomDraws::of(grid),
            resumed_rows: self.resumed_rows,
            chunk_points: self.chunk_points,
            ring_steps: self.ring_steps,
            seconds: self.seconds,
            ring_steps_per_second: self.ring_steps / self.seconds.max(1e-9),
            peak_rss_bytes: peak_rss_bytes(),
            warnings: integrator.warnings(),
            csv: self.csv.display().to_string(),
            csv_sha256: self.csv_sha256.clone(),
            outputs: std::iter::once(self.csv.display().to_string()).chain(outputs).collect(),
            shards: Vec::new(),
            mixed: self.mixed.clone(),
            format: crate::output::Format::Csv.extension().into(),
        }
    }
}

/// Which source computed the rows of a partial CSV: each from its first row on.
pub type Sources = Vec<(usize, Source)>;

/// The sources a partial file's record lists under `sources` (none in a record from before
/// they were recorded).
pub fn sources_of(record: &serde_json::Value) -> Sources {
    record["sources"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|e| {
            let from = e["from_row"].as_u64()? as usize;
            Some((from, serde_json::from_value(e["source"].clone()).ok()?))
        })
        .collect()
}

/// `sources` as a record lists them.
pub fn sources_json(sources: &Sources) -> serde_json::Value {
    serde_json::json!(sources
        .iter()
        .map(|(from, s)| serde_json::json!({"from_row": from, "source": s}))
        .collect::<Vec<_>>())
}

/// The sources of a partial file whose `rows` rows `sources` computed, going on with
/// `source`: refused ([`Unfinished::Mixed`]) when `source` is not the last of them, unless
/// `allow_mixed` (then it is added from row `rows` on). Rows of a record that lists no source
/// are not taken as `source`'s.
pub fn go_on_with(
    partial: &Path,
    mut sources: Sources,
    rows: usize,
    source: &Source,
    allow_mixed: bool,
) -> Result<Sources, Error> {
    let last = sources.last().map(|(_, s)| s.clone());
    if rows > 0 && last.as_ref() != Some(source) {
        if !allow_mixed {
            return Err(Error::Unfinished(Unfinished::Mixed {
                partial: partial.to_path_buf(),
                rows,
                recorded: last.map_or("an unrecorded backend".into(), |s| s.to_string()),
                now: source.to_string(),
            }));
        }
        if sources.is_empty() {
            let unknown =
                Source { kind: "unknown".into(), precision: "unknown".into(), adapter: None };
            sources.push((0, unknown));
        }
        sources.push((rows, source.clone()));
    } else if sources.is_empty() {
        sources.push((0, source.clone()));
    }
    Ok(sources)
}

/// The rows of each source of a table of `rows` rows, for a manifest: empty when one source
/// computed them all.
pub fn row_sources(sources: &Sources, rows: usize) -> Vec<RowSource> {
    match sources.len() {
        0 | 1 => Vec::new(),
        k => (0..k)
            .map(|i| RowSource {
                rows: [sources[i].0, sources.get(i + 1).map_or(rows, |s| s.0)],
                source: sources[i].1.clone(),
            })
            .collect(),
    }
}

/// The partial CSV, opened for appending after its last complete row; how many rows it holds,
/// and which source computed which of them (each entry from its first row on). `meta` is what
/// it must belong to (grid, shard); `source` what computes the rows now.
fn open_partial(
    out: &Path,
    meta: &serde_json::Value,
    source: &Source,
    header: &str,
    resume: Resume,
) -> Result<(File, usize, Sources), Error> {
    let (path, meta_path) = (partial_path(out), partial_meta_path(out));
    if path.exists() && !resume.on {
        return Err(Error::Unfinished(Unfinished::Exists {
            out: out.to_path_buf(),
            partial: path.clone(),
        }));
    }
    let write_meta = |sources: &Sources| {
        let mut m = meta.clone();
        m["sources"] = sources_json(sources);
        let io = |e| Error::Usage(format!("cannot write output {}: {e}", meta_path.display()));
        std::fs::write(&meta_path, serde_json::to_string_pretty(&m).unwrap() + "\n").map_err(io)
    };
    if resume.on && path.exists() {
        let recorded: serde_json::Value = std::fs::read_to_string(&meta_path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| {
                Error::Unfinished(Unfinished::NoRecord {
                    record: meta_path.clone(),
                    partial: path.clone(),
                })
            })?;
        let mut what = recorded.clone();
        if let Some(o) = what.as_object_mut() {
            o.remove("sources");
        }
        if what != *meta {
            return Err(Error::Unfinished(Unfinished::Foreign {
                partial: path.clone(),
                recorded: what.to_string(),
                expected: meta.to_string(),
            }));
        }
        let f = OpenOptions::new().read(true).write(true).open(&path).map_err(|e| Error::Io {
            what: "cannot open",
            path: path.clone(),
            source: e,
        })?;
        let (f, rows) = keep_whole_rows(f, &path, header)?;
        let before = sources_of(&recorded);
        let sources = go_on_with(&path, before.clone(), rows, source, resume.allow_mixed)?;
        if sources != before {
            write_meta(&sources)?;
        }
        return Ok((f, rows, sources));
    }
    let sources = vec![(0, source.clone())];
    write_meta(&sources)?;
    let io = |p: &Path, e| Error::Usage(format!("cannot write output {}: {e}", p.display()));
    let mut f = File::create(&path).map_err(|e| io(&path, e))?;
    writeln!(f, "{header}").and_then(|_| f.sync_all()).map_err(|e| io(&path, e))?;
    Ok((f, 0, sources))
}

/// The partial CSV `f` cut after its last complete line and positioned at its end: the header
/// (which must be `header`) and every row ended by a newline; how many rows it keeps.
fn keep_whole_rows(mut f: File, path: &Path, header: &str) -> Result<(File, usize), Error> {
    let (mut kept, mut lines) = (0u64, 0usize);
    let mut reader = BufReader::new(&mut f);
    let mut line = Vec::new();
    let mut first = None;
    loop {
        line.clear();
        let k = reader.read_until(b'\n', &mut line).map_err(|e| Error::Io {
            what: "cannot read",
            path: path.to_path_buf(),
            source: e,
        })?;
        if k == 0 || line.last() != Some(&b'\n') {
            break;
        }
        if first.is_none() {
            first = Some(String::from_utf8_lossy(&line).trim_end().to_string());
        }
        kept += k as u64;
        lines += 1;
    }
    drop(reader);
    if first.as_deref() != Some(header) {
        return Err(Error::Unfinished(Unfinished::Header { partial: path.to_path_buf() }));
    }
    f.set_len(kept)
        .and_then(|_| f.seek(std::io::SeekFrom::End(0)).map(|_| ()))
        .map_err(|e| Error::Io { what: "cannot truncate", path: path.to_path_buf(), source: e })?;
    Ok((f, lines - 1))
}

/// Compute `shard` of `grid` into `out` (see the module docs). `progress` is told the rows
/// done, of all, and the rate after every chunk, once the chunk is on disk; an error from it
/// (an interrupt) stops the scan there, the partial file resumable.
pub fn run(
    grid: &Grid,
    integrator: &dyn Integrator,
    shard: Shard,
    out: &Path,
    resume: Resume,
    chunk: usize,
    progress: &mut dyn FnMut(usize, usize, f64) -> Result<(), Error>,
) -> Result<Outcome, Error> {
    let range = shard.range(grid.len());
    let header = {
        let mut w = ::csv::Writer::from_writer(Vec::new());
        w.write_record(crate::output::columns(grid)).unwrap();
        String::from_utf8(w.into_inner().unwrap()).unwrap().trim_end().to_string()
    };
    let meta = serde_json::json!({
        "grid_sha256": fingerprint(grid),
        "shard": shard.to_string(),
        "points": [range.start, range.end],
    });
    let source = Source::of(&integrator.device());
    let (mut file, done, sources) = open_partial(out, &meta, &source, &header, resume)?;
    let path = partial_path(out);
    let io = |e| Error::Io { what: "cannot write", path: path.clone(), source: e };
    // A sweep continues along its rows: it runs as one chunk.
    let per_chunk = if grid.plan.sweep == Sweep::None { chunk } else { range.len() };
    // The rows are formatted on the CPU backend's threads, or every core beside a GPU.
    let threads = match integrator.device() {
        Device::Cpu { threads } => threads,
        Device::Gpu(..) => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let start = Instant::now();
    let (mut diverged, mut steps) = (0, 0.0);
    let mut at = range.start + done.min(range.len());
    progress(at - range.start, range.len(), 0.0)?;
    while at < range.end {
        let end = range.end.min(at + per_chunk);
        let rows = crate::engine::evaluate::points(integrator, grid, at..end)?;
        diverged += rows.iter().filter(|o| o.status != Status::Ok).count();
        steps +=
            rows.iter().map(|o| crate::engine::evaluate::ring_steps_of(&grid.plan, o)).sum::<f64>();
        {
            let mut w = std::io::BufWriter::new(&mut file);
            crate::output::csv::write_rows(grid, at, &rows, threads, &mut w).map_err(io)?;
            w.flush().map_err(io)?;
        }
        file.sync_data().map_err(io)?;
        at = end;
        let secs = start.elapsed().as_secs_f64();
        progress(at - range.start, range.len(), steps / secs.max(1e-9))?;
    }
    file.sync_all().map_err(io)?;
    drop(file);
    let seconds = start.elapsed().as_secs_f64();
    let csv_sha256 = file_sha256(&path).map_err(io)?;
    Ok(Outcome {
        points: range.len(),
        resumed_rows: done,
        diverged,
        ring_steps: steps,
        seconds,
        csv_sha256,
        csv: out.to_path_buf(),
        chunk_points: chunk,
        mixed: row_sources(&sources, range.len()),
    })
}

/// Convert the finished partial CSV of `out` into the Parquet file `out` (atomically), with
/// the deterministic part of `manifest` in its metadata, and record the file's checksum and
/// format in `manifest`. The partial files stay until [`drop_partial`], so a run killed in
/// between resumes with nothing left to compute.
pub fn finish_parquet(out: &Path, manifest: &mut Manifest) -> Result<(), Error> {
    let csv = partial_path(out);
    manifest.format = crate::output::Format::Parquet.extension().into();
    let metadata = manifest.metadata();
    crate::atomic::write_file(out, |w| crate::output::parquet::write_csv_rows(&csv, &metadata, w))?;
    manifest.csv_sha256 = file_sha256(out).map_err(|e| Error::Io {
        what: "cannot read",
        path: out.to_path_buf(),
        source: e,
    })?;
    Ok(())
}

/// Remove the partial CSV of `out` and its sidecar (the scan is written).
pub fn drop_partial(out: &Path) {
    for p in [partial_path(out), partial_meta_path(out)] {
        let _ = std::fs::remove_file(p);
    }
}

/// Rename the finished partial CSV onto `out` and drop its sidecar.
pub fn finish(out: &Path) -> Result<(), Error> {
    let path = partial_path(out);
    std::fs::rename(&path, out).map_err(|e| Error::Io {
        what: "cannot write",
        path: out.to_path_buf(),
        source: e,
    })?;
    let _ = std::fs::remove_file(partial_meta_path(out));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chunk holds about the same work and memory whatever N: 2¹⁶ points of N = 3 on the
    /// CPU at most, 3·2¹⁶ / N for larger rings, four times as many on a hardware GPU; the work
    /// per chunk is that of 5e8 ring-steps of N = 3 (1.5e9 gyroscope-steps).
    #[test]
    fn chunks_hold_about_the_same_work_and_memory_for_any_ring_size() {
        let grid = |n: usize, periods: u32| {
            Grid::from_toml(&format!(
                "[model]\nn = {n}\n[axes]\nlambda = {{ from = -1, to = 0, steps = 1000 }}\n\
                 [integration]\ntransient_periods = {periods}\nmeasure_periods = 4\n"
            ))
            .unwrap()
        };
        let cpu = Device::Cpu { threads: 2 };
        let hardware = Device::Gpu(
            Box::new(wgpu::AdapterInfo::new(wgpu::DeviceType::DiscreteGpu, wgpu::Backend::Vulkan)),
            crate::engine::backend::gpu::Precision::F32,
        );
        // Short runs: memory bounds the chunk.
        assert_eq!(chunk_points(&grid(3, 4), &cpu, None), 1 << 16);
        assert_eq!(chunk_points(&grid(1024, 4), &cpu, None), 192);
        assert_eq!(chunk_points(&grid(3, 4), &hardware, None), 1 << 18);
        // Long runs: work bounds it, in gyroscope-steps.
        let work = |n: usize, d: &Device| {
            let g = grid(n, 2000);
            chunk_points(&g, d, None) as f64 * ring_steps(&g.plan, 1) * n as f64
        };
        for n in [3, 8, 64] {
            assert!((work(n, &cpu) / CHUNK_WORK - 1.0).abs() < 0.01, "N = {n}");
        }
        assert_eq!(chunk_points(&grid(8, 4), &cpu, Some(7)), 7);
    }

    #[test]
    fn shards_cover_the_grid_once_in_order() {
        for (len, n) in [(10, 3), (7, 7), (5, 8), (1_000_003, 16)] {
            let mut next = 0;
            for i in 0..n {
                let r = Shard { index: i, count: n }.range(len);
                assert_eq!(r.start, next);
                next = r.end;
            }
            assert_eq!(next, len);
        }
        assert_eq!("3/16".parse::<Shard>().unwrap(), Shard { index: 3, count: 16 });
        for bad in ["16/16", "1", "a/2", "1/0", "-1/3"] {
            assert!(bad.parse::<Shard>().unwrap_err().contains("i/n"), "{bad}");
        }
    }
}
