//! Command line: `gyroscan scan`, `gyroscan validate`, `gyroscan bench`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Parser, Subcommand};

use crate::backend::{self, Backend, BackendChoice};
use crate::error::Error;
use crate::grid::{Grid, DEFAULT_GRID};
use crate::integration::ring_steps;
use crate::output::csv::{HeatmapCsv, LongCsv};
use crate::output::manifest::Manifest;
use crate::output::{Output, Pending, Table};
use crate::validate::Report;

#[derive(Parser, Debug)]
#[command(
    name = "gyroscan",
    version,
    about = "Maps where a ring of coupled vibratory gyroscopes synchronizes"
)]
#[command(
    after_help = "Exit codes: 0 success, 1 runtime failure, 2 bad input (grid file or arguments)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Integrate one ring per grid point and write one CSV row per point.
    Scan(ScanArgs),
    /// Run grid points on the GPU (f32) and on the CPU reference (f64) and compare.
    Validate(ValidateArgs),
    /// Ring-steps per second of each available backend for N = 3 and N = 8.
    Bench(BenchArgs),
    /// Locate the critical coupling λ_c of the synchronized state for every combination of the
    /// other axes (bisection on its leading Floquet multiplier).
    Boundary(BoundaryArgs),
    /// Join the CSVs of `scan --shard i/n` runs into the CSV of the whole grid.
    Merge(MergeArgs),
    /// Draw one column of a scan's CSV over two axes as a PNG map.
    Plot(PlotArgs),
    /// Frequency response of one gyroscope: every branch of the averaged equations (Appendix A)
    /// along the grid's drive_frequency axis, with stability and saddle-nodes, and with
    /// --sweeps the simulated up- and down-sweeps of w_d beside them.
    Response(ResponseArgs),
    /// Mean-value equilibria of the ring (eq. B2a): every real solution of
    /// κ x_j + μ x_j³ − λ (x_{j+1} − 2 x_j + x_{j−1}) = 0, with its stability.
    Equilibria(EquilibriaArgs),
}

#[derive(Args, Debug)]
pub struct ResponseArgs {
    /// Grid file (TOML) whose last axis is drive_frequency (rad/s); at most one other axis.
    #[arg(long, value_name = "FILE")]
    pub grid: PathBuf,
    /// Output CSV [default: the grid file's name with .response.csv, in the current directory].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// Also integrate an up- and a down-sweep of w_d (each point from the previous point's
    /// final state) with the grid's [integration] settings.
    #[arg(long)]
    pub sweeps: bool,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct EquilibriaArgs {
    /// Ring size N.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(2..=8))]
    pub n: u32,
    /// κ: linear stiffness (N/m) [default: Table I].
    #[arg(long, default_value_t = 2.6494, allow_hyphen_values = true)]
    pub stiffness: f64,
    /// μ: cubic stiffness (N/m³) [default: Table I].
    #[arg(long, default_value_t = 2.933, allow_hyphen_values = true)]
    pub cubic: f64,
    /// λ: coupling (N/m).
    #[arg(long, default_value_t = -0.883, allow_hyphen_values = true)]
    pub lambda: f64,
    /// Output CSV [default: stdout].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// The long CSV of a scan (or a merge).
    #[arg(value_name = "FILE.csv")]
    pub csv: PathBuf,
    /// Column on the horizontal axis.
    #[arg(long, value_name = "COLUMN")]
    pub x: String,
    /// Column on the vertical axis.
    #[arg(long, value_name = "COLUMN")]
    pub y: String,
    /// Column to colour by: numeric (colour bar) or categorical such as `class` (legend).
    #[arg(long, value_name = "COLUMN", default_value = "class")]
    pub z: String,
    /// Colour by log10 of z.
    #[arg(long)]
    pub log: bool,
    /// A `gyroscan boundary` CSV whose λ_c locus is drawn on the map.
    #[arg(long, value_name = "FILE.csv")]
    pub boundary: Option<PathBuf>,
    /// The PNG [default: FILE.Z.png beside the CSV].
    #[arg(long, value_name = "FILE.png")]
    pub out: Option<PathBuf>,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct BoundaryArgs {
    /// Grid file (TOML) with a `lambda` axis bracketing the search.
    #[arg(long, value_name = "FILE")]
    pub grid: PathBuf,
    /// The parameter to locate (only `lambda` today).
    #[arg(long, value_name = "KEY", value_parser = ["lambda"])]
    pub along: String,
    /// Output CSV [default: the grid file's name with .boundary.csv, in the current directory].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct DeviceArgs {
    /// Where to integrate.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Pick the GPU adapter whose name contains NAME (case-insensitive).
    #[arg(long, value_name = "NAME")]
    pub adapter: Option<String>,
    /// CPU threads [default: all cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub threads: Option<u32>,
}

impl DeviceArgs {
    fn threads(&self) -> usize {
        self.threads.map(|t| t as usize).unwrap_or_else(rayon::current_num_threads)
    }
}

#[derive(Args, Debug)]
pub struct ScanArgs {
    /// Grid file (TOML); without it, the embedded default grid (examples/adlambda.toml).
    #[arg(long, value_name = "FILE", conflicts_with = "manifest")]
    pub grid: Option<PathBuf>,
    /// Run the grid recorded in this manifest (of an earlier scan) again.
    #[arg(long, value_name = "FILE.json")]
    pub manifest: Option<PathBuf>,
    /// Output CSV [default: the grid file's name with .csv, in the current directory; with
    /// --manifest, its name with .rerun.csv]; a JSON manifest goes beside it (same name, .json).
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Also write the matrix CSV of observable Z over a 2-axis grid (repeatable).
    #[arg(long, value_name = "Z")]
    pub heatmap: Vec<String>,
    /// Finish the unfinished scan of the same grid into the same --out, keeping its rows.
    #[arg(long)]
    pub resume: bool,
    /// Compute part I of N contiguous parts of the grid (0 <= I < N); join them with
    /// `gyroscan merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<crate::scan::Shard>,
    /// Points per chunk written to disk [default: about 5e8 ring-steps of work, 2e10 on a
    /// hardware GPU].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    pub chunk_points: Option<u64>,
    /// Also draw the map of `class` over the grid's two axes to FILE.png (beside the CSV).
    #[arg(long)]
    pub png: bool,
    /// Run even a grid estimated at more than a day of work on this device.
    #[arg(long)]
    pub force: bool,
    /// Print nothing on stderr but errors (and no progress bar).
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard CSVs of one grid (each with its manifest beside it), in any order.
    #[arg(required = true, value_name = "SHARD.csv")]
    pub shards: Vec<PathBuf>,
    /// The merged CSV; its manifest goes beside it.
    #[arg(long, value_name = "FILE.csv")]
    pub out: PathBuf,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    /// Grid file (TOML); without it, the embedded default grid.
    #[arg(long, value_name = "FILE")]
    pub grid: Option<PathBuf>,
    /// Number of points to compare, evenly spread over the grid [default: all, at most 4096].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    pub sample: Option<u64>,
    /// Pick the GPU adapter whose name contains NAME.
    #[arg(long, value_name = "NAME")]
    pub adapter: Option<String>,
    /// CPU threads for the reference [default: all cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub threads: Option<u32>,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Rings per batch of the fixed workload.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u64).range(64..=16_777_216))]
    pub rings: u64,
    /// Drive periods per ring (half transient, half measured).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(2..=100_000))]
    pub periods: u64,
    /// Pick the GPU adapter whose name contains NAME.
    #[arg(long, value_name = "NAME")]
    pub adapter: Option<String>,
    /// CPU threads [default: all cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub threads: Option<u32>,
    /// Skip the CPU backend.
    #[arg(long)]
    pub no_cpu: bool,
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Scan(args) => scan(args),
        Command::Validate(args) => validate(args),
        Command::Bench(args) => bench(args),
        Command::Boundary(args) => boundary(args),
        Command::Merge(args) => crate::merge::merge(&args.shards, &args.out, args.quiet),
        Command::Plot(args) => plot(args),
        Command::Response(args) => response(args),
        Command::Equilibria(args) => equilibria(args),
    }
}

fn response(args: ResponseArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    crate::response::check(&grid).map_err(|(key, message)| Error::Grid {
        path: name.clone(),
        source: crate::error::GridError::key(key, message),
    })?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.grid.file_stem().map(|s| s.to_string_lossy().into_owned());
        PathBuf::from(format!("{}.response.csv", stem.unwrap_or_else(|| "grid".into())))
    });
    if same_file(&args.grid, &out) {
        return Err(Error::Usage(format!("--out {} would overwrite the grid file", out.display())));
    }
    let pending = Pending::open(&[&out])?;
    let start = Instant::now();
    let backend = if args.sweeps { Some(open_backend(&args.device, args.quiet)?) } else { None };
    let table = crate::response::table(&grid, backend.as_ref())?;
    let outputs: Vec<Box<dyn Output>> = vec![Box::new(LongCsv { path: out.clone() })];
    pending.write_all(&outputs, &grid, &table)?;
    if !args.quiet {
        let count = |what: &str| table.rows.iter().filter(|r| r.iter().any(|c| c == what)).count();
        eprintln!(
            "gyroscan response: grid {name}: {} averaged points, {} saddle-nodes{}, {:.2} s",
            count("averaged"),
            count("saddle_node"),
            match &backend {
                Some(b) => format!(", sweeps on {}", b.describe()),
                None => String::new(),
            },
            start.elapsed().as_secs_f64()
        );
        eprintln!("gyroscan: wrote {}", out.display());
    }
    Ok(())
}

fn equilibria(args: EquilibriaArgs) -> Result<(), Error> {
    for (key, v) in
        [("--stiffness", args.stiffness), ("--cubic", args.cubic), ("--lambda", args.lambda)]
    {
        if !v.is_finite() {
            return Err(Error::Usage(format!("{key} must be a finite number, got {v}")));
        }
    }
    if args.cubic == 0.0 {
        return Err(Error::Usage(
            "--cubic must not be 0 (the equilibria of a linear ring are a subspace)".into(),
        ));
    }
    let n = args.n as usize;
    let found = crate::equilibria::solve(n, args.stiffness, args.cubic, args.lambda);
    let mut text = String::new();
    let mut header: Vec<String> = (1..=n).map(|j| format!("x_{j}")).collect();
    header.extend(["pattern", "unstable_directions", "stable"].map(String::from));
    text.push_str(&header.join(","));
    text.push('\n');
    for e in &found {
        let mut r: Vec<String> = e.x.iter().map(|&v| crate::output::cell(v)).collect();
        r.extend([e.pattern(), e.unstable_directions.to_string(), e.stable().to_string()]);
        text.push_str(&r.join(","));
        text.push('\n');
    }
    match &args.out {
        None => print!("{text}"),
        Some(path) => {
            let tmp = crate::output::temp_path(path);
            std::fs::write(&tmp, &text)
                .and_then(|_| std::fs::rename(&tmp, path))
                .map_err(|source| Error::Io { what: "cannot write", path: path.clone(), source })?;
        }
    }
    Ok(())
}

fn read_grid(path: Option<&Path>) -> Result<(String, Grid), Error> {
    let (name, text) = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| Error::Usage(format!("cannot read grid file {}: {e}", p.display())))?;
            (p.display().to_string(), text)
        }
        None => {
            ("(embedded default: examples/adlambda.toml)".to_string(), DEFAULT_GRID.to_string())
        }
    };
    let grid =
        Grid::from_toml(&text).map_err(|source| Error::Grid { path: name.clone(), source })?;
    Ok((name, grid))
}

fn default_out(grid: Option<&Path>) -> PathBuf {
    let stem = grid
        .and_then(|g| g.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "adlambda".to_string());
    PathBuf::from(format!("{stem}.csv"))
}

/// Whether two paths name the same existing file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

fn open_backend(device: &DeviceArgs, quiet: bool) -> Result<Backend, Error> {
    let sel = backend::select(device.backend, device.adapter.as_deref(), device.threads())?;
    if let (Some(why), false) = (&sel.fallback, quiet) {
        eprintln!("gyroscan: {why}; computing on the CPU");
    }
    Ok(sel.backend)
}

fn device_json(backend: &Backend) -> serde_json::Value {
    match backend {
        Backend::Cpu { threads } => {
            serde_json::json!({ "kind": "cpu", "precision": "f64", "threads": threads })
        }
        Backend::Gpu(g) => {
            let info = g.adapter_info();
            serde_json::json!({
                "kind": "gpu",
                "precision": "f32",
                "adapter": info.name,
                "api": format!("{:?}", info.backend),
                "device_type": format!("{:?}", info.device_type),
                "driver": format!("{} {}", info.driver, info.driver_info),
            })
        }
    }
}

/// Render `spec` from `csv` to `png` through a temporary file, so that a failed drawing leaves
/// nothing behind.
fn write_png(csv: &Path, spec: &crate::output::png::PlotSpec, png: &Path) -> Result<(), Error> {
    write_picture(png, |tmp| crate::output::png::render(csv, spec, tmp).map(|_| ()))
}

/// Draw with `render` into a temporary file beside `png` (its name ends in `.png`, from which
/// plotters picks the encoder) and rename it onto `png`: nothing half drawn is left behind.
fn write_picture(png: &Path, render: impl FnOnce(&Path) -> Result<(), Error>) -> Result<(), Error> {
    let name = png.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = png.with_file_name(format!(".{name}.tmp{}.png", std::process::id()));
    let result = render(&tmp).and_then(|_| {
        std::fs::rename(&tmp, png).map_err(|source| Error::Io {
            what: "cannot write",
            path: png.to_path_buf(),
            source,
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn plot(args: PlotArgs) -> Result<(), Error> {
    // A response CSV is drawn as resonance curves of --y over drive_frequency, a scan's as a
    // map of --z.
    let header: Vec<String> = ::csv::Reader::from_path(&args.csv)
        .and_then(|mut r| r.headers().map(|h| h.iter().map(String::from).collect()))
        .unwrap_or_default();
    let response = crate::output::png::is_response(&header);
    let column = if response { &args.y } else { &args.z };
    let out = args.out.clone().unwrap_or_else(|| args.csv.with_extension(format!("{column}.png")));
    if same_file(&args.csv, &out) {
        return Err(Error::Usage(format!(
            "--out {} is the CSV itself; choose another path",
            out.display()
        )));
    }
    if response {
        if args.x != "drive_frequency" {
            return Err(Error::Usage(format!(
                "--x {}: a response CSV is drawn over drive_frequency",
                args.x
            )));
        }
        write_picture(&out, |tmp| crate::output::png::render_response(&args.csv, &args.y, tmp))?;
    } else {
        let spec = crate::output::png::PlotSpec {
            x: args.x,
            y: args.y,
            z: args.z,
            log: args.log,
            boundary: args.boundary,
        };
        write_png(&args.csv, &spec, &out)?;
    }
    if !args.quiet {
        eprintln!("gyroscan: wrote {}", out.display());
    }
    Ok(())
}

/// The map `scan --png` draws: `class` over the grid's two axes of more than one value.
fn class_map(grid: &Grid) -> Result<crate::output::png::PlotSpec, Error> {
    let swept: Vec<&str> =
        grid.axes.iter().filter(|a| a.steps > 1).map(|a| a.param.key()).collect();
    match swept[..] {
        [y, x] => Ok(crate::output::png::PlotSpec {
            x: x.to_string(),
            y: y.to_string(),
            z: "class".to_string(),
            log: false,
            boundary: None,
        }),
        _ => Err(Error::Usage(format!(
            "--png draws a map over two axes; this grid sweeps {} (use `gyroscan plot` on the CSV)",
            swept.len()
        ))),
    }
}

/// The grid recorded in a scan manifest.
fn read_manifest(path: &Path) -> Result<(String, Grid), Error> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Usage(format!("cannot read manifest {name}: {e}")))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::Usage(format!("manifest {name}: not JSON ({e})")))?;
    let toml = value["grid_toml"].as_str().ok_or_else(|| {
        Error::Usage(format!(
            "manifest {name}: no `grid_toml`; is it the manifest of a gyroscan scan?"
        ))
    })?;
    let grid = Grid::from_toml(toml)
        .map_err(|source| Error::Grid { path: format!("{name} (grid_toml)"), source })?;
    Ok((name, grid))
}

fn scan(args: ScanArgs) -> Result<(), Error> {
    let (name, grid) = match &args.manifest {
        Some(m) => read_manifest(m)?,
        None => read_grid(args.grid.as_deref())?,
    };
    let out = match (&args.out, &args.manifest) {
        (Some(o), _) => o.clone(),
        (None, Some(m)) => m.with_extension("rerun.csv"),
        (None, None) => default_out(args.grid.as_deref()),
    };
    let manifest_path = Manifest::path_for(&out);
    for input in args.grid.iter().chain(&args.manifest) {
        if same_file(input, &out) || same_file(input, &manifest_path) {
            return Err(Error::Usage(format!(
                "--out {} would overwrite the input {}; choose another output path",
                out.display(),
                input.display()
            )));
        }
    }
    let shard = args.shard.unwrap_or(crate::scan::Shard::WHOLE);
    if shard.count > 1 && grid.integration.sweep != crate::sweep::Sweep::None {
        return Err(Error::Usage(
            "--shard: a sweep continues along whole rows of the grid and cannot be sharded; run it whole".into(),
        ));
    }
    if shard.count > 1 && !args.heatmap.is_empty() {
        return Err(Error::Usage(
            "--heatmap needs the whole grid: drop it from the shards (merge them first)".into(),
        ));
    }
    let png = match args.png {
        true if shard.count > 1 => {
            return Err(Error::Usage("--png needs the whole grid: drop it from the shards".into()))
        }
        true => Some((class_map(&grid)?, out.with_extension("png"))),
        false => None,
    };
    let mut outputs: Vec<Box<dyn Output>> = Vec::new();
    for z in &args.heatmap {
        outputs.push(Box::new(HeatmapCsv::new(&out, &grid, z)?));
    }
    let mut paths: Vec<&Path> = outputs.iter().map(|o| o.path()).collect();
    paths.push(&manifest_path);
    let pending = Pending::open(&paths)?;
    let backend = open_backend(&args.device, args.quiet)?;

    let range = shard.range(grid.len());
    let points = range.len();
    let steps = ring_steps(&grid.integration, points);
    let part = if shard.count > 1 {
        format!(" (shard {shard}: points {}..{} of {})", range.start, range.end, grid.len())
    } else {
        String::new()
    };
    if !args.quiet {
        eprintln!(
            "gyroscan: grid {name}: {points} points{part}, N = {}, {steps:.3e} ring-steps, on {}",
            ring_sizes(&grid),
            backend.describe_for(&grid)
        );
    }
    let (seconds, rate) = crate::scan::estimate(&grid, points, &backend);
    if seconds > crate::scan::MAX_SECONDS && !args.force {
        return Err(Error::Usage(format!(
            "grid {name}: {points} points, {steps:.2e} ring-steps of N <= {}, about {} on {} \
             (at a rough {rate:.0e} gyroscope-steps/s) and {} MB of memory at most: more than a \
             day; shrink the grid or pass --force",
            grid.max_n(),
            crate::scan::duration(seconds),
            backend.describe_for(&grid),
            crate::scan::MEMORY_BOUND_MB,
        )));
    }
    let chunk = crate::scan::chunk_points(&grid, &backend, args.chunk_points.map(|k| k as usize));
    let bar = progress_bar(points, args.quiet);
    let mut report = |done: usize, _total: usize, rate: f64| {
        if let Some(b) = &bar {
            b.set_position(done as u64);
            if rate > 0.0 {
                b.set_message(format!("{rate:.2e} ring-steps/s"));
            }
        }
    };
    let outcome = crate::scan::run(&grid, &backend, shard, &out, args.resume, chunk, &mut report)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if !args.quiet {
        for w in backend.warnings() {
            eprintln!("gyroscan: warning: {w}");
        }
    }
    crate::scan::finish(&out)?;
    if let Some((spec, path)) = &png {
        write_png(&out, spec, path)?;
    }
    let columns: Vec<String> = args.heatmap.clone();
    let table = crate::scan::read_columns(&out, &columns)?;
    let rate = outcome.ring_steps / outcome.seconds.max(1e-9);
    let value = serde_json::json!({
        "gyroscan": env!("CARGO_PKG_VERSION"),
        "grid": name,
        "grid_toml": grid.resolved_toml(),
        "grid_sha256": crate::scan::fingerprint(&grid),
        "shard": { "index": shard.index, "count": shard.count, "points": [range.start, range.end] },
        "points": points,
        "n": grid.max_n(),
        "diverged": outcome.diverged,
        "backend": device_json(&backend),
        "sweep": grid.integration.sweep.name(),
        "seed": grid.integration.seed,
        "realizations": grid.integration.realizations,
        "random_draws": random_draws(&grid),
        "resumed_rows": outcome.resumed_rows,
        "chunk_points": chunk,
        "ring_steps": outcome.ring_steps,
        "seconds": outcome.seconds,
        "ring_steps_per_second": rate,
        "peak_rss_bytes": crate::scan::peak_rss_bytes(),
        "warnings": backend.warnings(),
        "csv": out.display().to_string(),
        "csv_sha256": outcome.csv_sha256,
        "outputs": std::iter::once(out.display().to_string())
            .chain(png.iter().map(|(_, p)| p.display().to_string()))
            .chain(outputs.iter().map(|o| o.path().display().to_string()))
            .collect::<Vec<_>>(),
    });
    outputs.push(Box::new(Manifest { path: manifest_path, value }));
    pending.write_all(&outputs, &grid, &table)?;
    if !args.quiet {
        let resumed = match outcome.resumed_rows {
            0 => String::new(),
            k => format!(", {k} rows kept from the unfinished run"),
        };
        eprintln!(
            "gyroscan: {points} points in {:.2} s ({rate:.3e} ring-steps/s), {} diverged{resumed}",
            outcome.seconds, outcome.diverged
        );
        eprintln!("gyroscan: wrote {}", out.display());
        if let Some((_, p)) = &png {
            eprintln!("gyroscan: wrote {}", p.display());
        }
        for o in &outputs {
            eprintln!("gyroscan: wrote {}", o.path().display());
        }
    }
    Ok(())
}

/// A progress bar on stderr when it is a terminal (points done, ETA, ring-steps/s).
fn progress_bar(points: usize, quiet: bool) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(points as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} points, {elapsed} elapsed, ETA {eta}, {msg}",
        )
        .expect("a valid template"),
    );
    Some(bar)
}

/// "3" or "3..8": the ring sizes of a grid.
fn ring_sizes(grid: &Grid) -> String {
    let small = grid
        .axes
        .iter()
        .filter(|a| a.param == crate::grid::Param::N)
        .flat_map(|a| a.values())
        .map(|v| v as usize)
        .min()
        .unwrap_or(grid.base.n);
    match grid.max_n() {
        big if big == small => big.to_string(),
        big => format!("{small}..{big}"),
    }
}

/// How every random number of the scan can be drawn again (README, "Realizations and noise"),
/// with the mass draws u_j of each realization listed.
fn random_draws(grid: &Grid) -> serde_json::Value {
    let n = grid.max_n();
    let masses: Vec<Vec<f64>> = (0..grid.integration.realizations.max(1))
        .map(|r| {
            let seed = grid.integration.seed.wrapping_add(r as u64);
            (0..n).map(|j| crate::model::params::mass_draw(seed, j)).collect()
        })
        .collect();
    serde_json::json!({
        "realization_seed": "seed + r for realization r = 0..realizations-1",
        "masses": "m_j = mass * (1 + mass_spread * u_j), u_j = mass_u[r][j]",
        "mass_u": masses,
        "noise": "Threefry-2x32-20; ring key = threefry((point lo, point hi), (seed_r lo, seed_r hi ^ 0x6e6f6973)), point = row index; draw of step k, gyroscope j = threefry((k, j), key) -> Box-Muller",
    })
}

/// Largest sample `validate` takes by default.
const VALIDATE_MAX: usize = 4096;

/// `k` grid indices spread evenly over `0..len` (all of them when k ≥ len).
pub fn sample(len: usize, k: usize) -> Vec<usize> {
    if k >= len {
        return (0..len).collect();
    }
    (0..k).map(|i| i * len / k).collect()
}

fn validate(args: ValidateArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(args.grid.as_deref())?;
    let k = args.sample.map(|k| k as usize).unwrap_or(VALIDATE_MAX);
    let index = sample(grid.len(), k);
    let gpu = backend::gpu::GpuBackend::new(args.adapter.as_deref())?;
    let threads = args.threads.map(|t| t as usize).unwrap_or_else(rayon::current_num_threads);
    eprintln!(
        "gyroscan validate: grid {name}: {} of {} points on {} against the cpu (f64)",
        index.len(),
        grid.len(),
        gpu.describe()
    );
    let mut cpu_rows = Vec::with_capacity(index.len());
    let mut gpu_rows = Vec::with_capacity(index.len());
    // Contiguous runs of the sample go to the GPU as one range each.
    let mut i = 0;
    while i < index.len() {
        let mut j = i + 1;
        while j < index.len() && index[j] == index[j - 1] + 1 {
            j += 1;
        }
        gpu_rows.extend(gpu.run(&grid, index[i]..index[j - 1] + 1)?);
        i = j;
    }
    let pool = backend::cpu::pool(threads)?;
    pool.install(|| {
        use rayon::prelude::*;
        cpu_rows.par_extend(index.par_iter().map(|&i| backend::cpu::run_point(&grid, i)));
    });
    let report = Report::compare(&cpu_rows, &gpu_rows, &index);
    print!("{}", report.render());
    if report.passed() {
        println!("validate: PASS");
        Ok(())
    } else {
        Err(Error::Backend("validate: FAIL: the GPU rows are outside the tolerances".into()))
    }
}

/// The fixed workload of `gyroscan bench`: `rings` couplings across the critical one.
pub fn bench_grid(n: usize, rings: u64, periods: u64) -> Grid {
    Grid::from_toml(&format!(
        "[model]\nn = {n}\n[axes]\nlambda = {{ from = -0.90, to = -0.86, steps = {rings} }}\n\
         [integration]\ntransient_periods = {}\nmeasure_periods = {}\nfloquet = false\n",
        periods - periods / 2,
        periods / 2
    ))
    .expect("the bench grid is valid")
}

fn bench(args: BenchArgs) -> Result<(), Error> {
    let threads = args.threads.map(|t| t as usize).unwrap_or_else(rayon::current_num_threads);
    let mut backends = Vec::new();
    if !args.no_cpu {
        backends.push(Backend::Cpu { threads });
    }
    match backend::gpu::GpuBackend::new(args.adapter.as_deref()) {
        Ok(g) => backends.push(Backend::Gpu(Box::new(g))),
        Err(e) => println!("gpu: not benchmarked: {e}"),
    }
    println!(
        "workload: {} rings x {} periods x 64 steps (N = 3 and N = 8, observables over half)",
        args.rings, args.periods
    );
    for b in &backends {
        for n in [3, 8] {
            let grid = bench_grid(n, args.rings, args.periods);
            // One warm-up (shader compilation, thread start), then the timed run.
            b.run(&grid, 0..grid.len().min(64))?;
            let start = Instant::now();
            b.run(&grid, 0..grid.len())?;
            let secs = start.elapsed().as_secs_f64();
            println!(
                "{:<4} N = {n}: {:.3e} ring-steps/s  ({:.3} s)  on {}",
                b.kind(),
                ring_steps(&grid.integration, grid.len()) / secs,
                secs,
                b.describe()
            );
        }
    }
    Ok(())
}

fn boundary(args: BoundaryArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.grid.file_stem().map(|s| s.to_string_lossy().into_owned());
        PathBuf::from(format!("{}.boundary.csv", stem.unwrap_or_else(|| "grid".into())))
    });
    if same_file(&args.grid, &out) {
        return Err(Error::Usage(format!("--out {} would overwrite the grid file", out.display())));
    }
    let threads = args.device.threads();
    let pending = Pending::open(&[&out])?;
    let backend = open_backend(&args.device, args.quiet)?;
    let start = Instant::now();
    let pool = backend::cpu::pool(threads)?;
    let cpu_eval = crate::boundary::cpu_multipliers(&grid.integration);
    let eval = |models: &[crate::model::Physical], states: &[&[f64]]| match &backend {
        Backend::Gpu(g) => backend::gpu_multipliers(g, models, &grid.integration, states)
            .map_err(|e| e.to_string()),
        Backend::Cpu { .. } => cpu_eval(models, states),
    };
    let (others, rows) = pool
        .install(|| crate::boundary::locus(&grid, &eval))
        .map_err(|msg| Error::Usage(format!("grid file {name}: {msg}")))?;
    let mut header: Vec<String> = others.iter().map(|a| a.param.key().to_string()).collect();
    header.extend(
        ["lambda_c", "bracket_width", "multiplier_kind", "lambda_c_linear_estimate"]
            .map(String::from),
    );
    let cells = rows
        .iter()
        .map(|c| {
            let mut r: Vec<String> = c.coords.iter().map(|&v| crate::output::cell(v)).collect();
            r.push(crate::output::cell(c.lambda_c));
            r.push(crate::output::cell(c.bracket_width));
            r.push(c.kind.map_or("none", |k| k.name()).to_string());
            r.push(crate::output::cell(c.linear_estimate));
            r
        })
        .collect();
    let table = Table { header, rows: cells };
    let outputs: Vec<Box<dyn Output>> = vec![Box::new(LongCsv { path: out.clone() })];
    pending.write_all(&outputs, &grid, &table)?;
    if !args.quiet {
        eprintln!(
            "gyroscan boundary: grid {name}: {} rows, tolerance {:e} in lambda, {:.2} s, multipliers on {}",
            rows.len(),
            grid.boundary_tolerance,
            start.elapsed().as_secs_f64(),
            backend.describe()
        );
        for c in rows.iter().take(5) {
            eprintln!(
                "  {:?}: lambda_c = {:.7} (linear estimate {:.7}), {}",
                c.coords,
                c.lambda_c,
                c.linear_estimate,
                c.kind.map_or("no crossing in the lambda range", |k| k.name())
            );
        }
        eprintln!("gyroscan: wrote {}", out.display());
    }
    Ok(())
}
