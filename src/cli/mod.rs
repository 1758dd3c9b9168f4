//! The command line: clap's argument types, and one file per command that turns its
//! arguments into one library call and a summary line. No domain work happens here.

mod bench;
mod boundary;
mod continuation;
pub mod embed;
mod equilibria;
mod format;
mod merge;
mod plot;
pub mod progress;
mod response;
mod scan;
mod trace;
mod validate;

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};

use crate::atomic::same_file;
use crate::engine::backend::gpu::GpuBackend;
use crate::engine::backend::{self, Choice, Integrator};
use crate::error::{Error, Unfinished};
use crate::grid::{Grid, DEFAULT_GRID};
use crate::output::check_paths;
use crate::output::scan::Shard;
use crate::output::slice::{GridSlice, Where};
pub use format::{FormatArg, FormatArgs};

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
    /// Follow the branches of periodic orbits along one parameter, stable or not, with their
    /// stability and special points (branch points, folds, period doublings, tori).
    Continue(ContinueArgs),
    /// Join the CSVs of `scan --shard i/n` runs into the CSV of the whole grid.
    Merge(MergeArgs),
    /// Draw one column of a scan's CSV over two axes as a PNG map.
    Plot(PlotArgs),
    /// Frequency response of one gyroscope: every branch of the averaged equations (Appendix A)
    /// along the grid's drive_frequency axis, with stability and saddle-nodes, and with
    /// --sweeps the simulated up- and down-sweeps of w_d beside them.
    Response(ResponseArgs),
    /// One point's trajectory: x_j(t), y_j(t) over the last periods of its measurement window
    /// and the amplitude spectrum of the summed sense output, on the CPU reference, from the
    /// scan row's own seeded start.
    Trace(TraceArgs),
    /// Mean-value equilibria of the ring (eq. B2a): every real solution of
    /// κ x_j + μ x_j³ − λ (x_{j+1} − 2 x_j + x_{j−1}) = 0, with its stability.
    Equilibria(EquilibriaArgs),
}

#[derive(Args, Debug)]
pub struct ResponseArgs {
    /// Grid file (TOML) whose last axis is drive_frequency (rad/s); at most one other axis.
    #[arg(long, value_name = "FILE")]
    pub grid: PathBuf,
    /// Output table [default: the grid file's name with .response.csv (.response.parquet with
    /// --format parquet), in the current directory].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub format: FormatArgs,
    /// Also integrate an up- and a down-sweep of w_d (each point from the previous point's
    /// final state) with the grid's `[integration]` settings.
    #[arg(long)]
    pub sweeps: bool,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct TraceArgs {
    /// Grid file (TOML).
    #[arg(long, value_name = "FILE")]
    pub grid: PathBuf,
    /// The point: its row number in the scan's CSV (0 = the first row).
    #[arg(long, value_name = "K", conflicts_with = "wheres")]
    pub point: Option<u64>,
    /// The point by the value of every swept axis (repeatable), each the nearest grid value.
    #[arg(long = "where", value_name = "KEY=VALUE")]
    pub wheres: Vec<Where>,
    /// Drive periods recorded, the last of the measurement window [default: 10, at most
    /// measure_periods].
    #[arg(long, value_name = "P", value_parser = clap::value_parser!(u64).range(1..))]
    pub periods: Option<u64>,
    /// Output CSV [default: the grid file's name with .trace.K.csv]; the spectrum goes beside
    /// it (.spectrum.csv in place of .csv).
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// The picture of the waveforms, as .png, .svg or .pdf by its extension [default: the
    /// output CSV's name with .png].
    #[arg(long, value_name = "FILE.png|svg|pdf")]
    pub picture: Option<PathBuf>,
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
    /// Output table [default: CSV on stdout].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub format: FormatArgs,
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
    /// Draw the rows where parameter KEY has the value nearest VALUE (repeatable); one more
    /// parameter column that varies is drawn as small multiples, one panel per value.
    #[arg(long = "where", value_name = "KEY=VALUE")]
    pub wheres: Vec<Where>,
    /// The picture's title [default: the columns and the parameters held fixed].
    #[arg(long, value_name = "TEXT")]
    pub title: Option<String>,
    /// The picture's size in pixels at 96 dpi, W×H [default: 960x640 for one panel].
    #[arg(long, value_name = "WxH", value_parser = crate::output::picture::parse_size)]
    pub size: Option<(u32, u32)>,
    /// A PNG's resolution: drawn at DPI/96 times --size, marked with DPI [default: 96].
    #[arg(long, value_name = "DPI")]
    pub dpi: Option<u32>,
    /// The picture, as .png, .svg or .pdf by its extension [default: FILE.Z.png beside the CSV].
    #[arg(long, value_name = "FILE.png|svg|pdf")]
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
    /// The parameter to locate: `lambda`, or any continuous model parameter the grid sweeps
    /// (A_d, Omega_z, drive_frequency, …), whose axis brackets the search.
    #[arg(long, value_name = "KEY")]
    pub along: String,
    /// Output table [default: the grid file's name with .boundary.csv (.boundary.parquet with
    /// --format parquet), in the current directory].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub format: FormatArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct ContinueArgs {
    /// Grid file (TOML); the axis of PARAM bounds the continuation (from its first value to its
    /// last), its other axes give the rows followed side by side.
    #[arg(long, value_name = "FILE")]
    pub grid: PathBuf,
    /// The parameter to follow: any model parameter the grid sweeps (lambda, A_d, Omega_z,
    /// drive_frequency, …).
    #[arg(long, value_name = "PARAM")]
    pub along: String,
    /// Output table [default: the grid file's name with .branches.csv (or .locus.csv; .parquet
    /// with --format parquet), in the current directory].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub format: FormatArgs,
    /// Continue each branch point found at the first value of the PARAM2 axis in (PARAM,
    /// PARAM2) across that axis: its curve, such as lambda_c over A_d, to FILE.locus.csv (laid
    /// out as a `gyroscan boundary` CSV, for `plot --boundary`) instead of the branches.
    #[arg(long, value_name = "PARAM2")]
    pub locus: Option<String>,
    /// Most points per branch (and per locus curve).
    #[arg(long, value_name = "K", default_value_t = 2000, value_parser = clap::value_parser!(u64).range(2..=1_000_000))]
    pub max_points: u64,
    /// Most branches per row: the first ones and those switched onto at branch points.
    #[arg(long, value_name = "K", default_value_t = 16, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub max_branches: u64,
    /// Also draw the bifurcation diagram, mean_x_2 over PARAM (the mean that tells the
    /// synchronized orbit, N = 3's (a, b, b) and its (0, +s, −s) apart), to FILE.png beside
    /// the CSV; of the first row where the grid has other axes (`gyroscan plot` draws any).
    #[arg(long)]
    pub png: bool,
    /// Where the Newton steps' Jacobians are computed: on a GPU all rows' at once (f32, the
    /// residuals in f64 on the CPU), or the CPU (f64, rows in parallel).
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Where to integrate: `--backend`, `--adapter`, `--threads`.
#[derive(Args, Debug)]
pub struct DeviceArgs {
    /// Where to integrate.
    #[arg(long, value_enum, env = "GYROSCAN_BACKEND", default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    #[command(flatten)]
    pub adapter: AdapterArgs,
}

/// `--adapter` and `--threads`: which GPU adapter, how many CPU threads.
#[derive(Args, Debug)]
pub struct AdapterArgs {
    /// Pick the GPU adapter whose name contains NAME (case-insensitive).
    #[arg(long, value_name = "NAME")]
    pub adapter: Option<String>,
    /// CPU threads [default: all cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub threads: Option<u32>,
    /// The GPU's arithmetic: f32, or f64 on an adapter with SHADER_F64 (the CPU backend is
    /// always f64).
    #[arg(long, value_enum, default_value_t = PrecisionArg::F32)]
    pub precision: PrecisionArg,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrecisionArg {
    F32,
    F64,
}

impl PrecisionArg {
    pub fn precision(self) -> crate::engine::backend::gpu::Precision {
        match self {
            PrecisionArg::F32 => crate::engine::backend::gpu::Precision::F32,
            PrecisionArg::F64 => crate::engine::backend::gpu::Precision::F64,
        }
    }
}

/// `--backend` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// The adapter --adapter names; without it the best GPU adapter or the CPU, whichever a
    /// short run measured faster for the grid's ring sizes (cached per device and driver in
    /// GYROSCAN_CACHE_DIR or ~/.cache/gyroscan), the CPU when there is no adapter.
    Auto,
    /// The f64 CPU reference integrator, on all cores.
    Cpu,
    /// WGSL compute shaders through wgpu (in --precision); an error when no adapter exists.
    Gpu,
}

impl AdapterArgs {
    /// `--threads`, all cores without it.
    pub fn threads(&self) -> usize {
        self.threads.map(|t| t as usize).unwrap_or_else(rayon::current_num_threads)
    }
}

impl DeviceArgs {
    /// The backend these arguments ask for, for `grid`; with `auto`, says on stderr (unless
    /// `quiet`) which it took and from what measured rates ([`crate::engine::auto`]).
    pub fn open(&self, grid: &Grid, quiet: bool) -> Result<Box<dyn Integrator>, Error> {
        let (adapter, threads) = (self.adapter.adapter.as_deref(), self.adapter.threads());
        let precision = self.adapter.precision.precision();
        let choice = match self.backend {
            BackendArg::Auto => {
                let (backend, note) =
                    crate::engine::auto::open(adapter, threads, precision, grid).map_err(flags)?;
                if let (Some(note), false) = (note, quiet) {
                    eprintln!("gyroscan: {note}");
                }
                return Ok(backend);
            }
            BackendArg::Cpu => Choice::Cpu,
            BackendArg::Gpu => Choice::Gpu,
        };
        backend::select(choice, adapter, threads, precision).map_err(flags)
    }
}

impl AdapterArgs {
    /// The GPU backend on the `--adapter` asked for (the best adapter without one).
    pub fn open_gpu(&self) -> Result<GpuBackend, Error> {
        GpuBackend::new_in(self.adapter.as_deref(), self.precision.precision()).map_err(flags)
    }
}

/// A library error in the words of the command line: the flag that chose the value at fault
/// (the library names values, not flags).
fn flags(e: Error) -> Error {
    match e {
        Error::NoSuchAdapter { want, adapters } => Error::Usage(format!(
            "--adapter {want}: no adapter's name contains it; adapters here: {}",
            adapters.join(", ")
        )),
        Error::NeedsWhere { ref axis, .. } => {
            Error::Usage(format!("{e}; choose one with --where {axis}=VALUE"))
        }
        Error::Unfinished(u) => Error::Usage(match u {
            Unfinished::Exists { out, partial } => format!(
                "an unfinished scan of {} is at {}: pass --resume to finish it, or delete that file to start again",
                out.display(),
                partial.display()
            ),
            Unfinished::Mixed { partial, rows, recorded, now } => format!(
                "--resume: {} holds {rows} rows computed on {recorded}, and this run computes on {now}; resume with the backend and adapter of those rows, or pass --allow-mixed to add rows of {now} (the manifest then records which rows came from which)",
                partial.display()
            ),
            other => format!("--resume: {other}"),
        }),
        e => e,
    }
}

/// `grid` seen through the `--where` choices, a bad one named by its flag.
fn slice(grid: &Grid, wheres: &[Where]) -> Result<GridSlice, Error> {
    GridSlice::new(grid, wheres).map_err(|e| match e {
        Error::Usage(m) => Error::Usage(format!("--where {m}")),
        e => e,
    })
}

/// [`check_paths`] of the outputs, which `--out` names.
fn check_outputs(paths: &[&Path]) -> Result<(), Error> {
    check_paths(paths).map_err(|e| match e {
        Error::Usage(m) => Error::Usage(format!("{m}; choose another --out")),
        e => e,
    })
}

#[derive(Args, Debug)]
pub struct ScanArgs {
    /// Grid file (TOML); without it, the embedded default grid (examples/adlambda.toml).
    #[arg(long, value_name = "FILE", conflicts_with = "manifest")]
    pub grid: Option<PathBuf>,
    /// Run the grid recorded in this manifest (of an earlier scan) again.
    #[arg(long, value_name = "FILE.json")]
    pub manifest: Option<PathBuf>,
    /// Output table, CSV or Parquet [default: the grid file's name with .csv (.parquet with
    /// --format parquet), in the current directory; with --manifest, its name with .rerun.csv];
    /// a JSON manifest goes beside it (same name, .json).
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub format: FormatArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Also write the matrix CSV of observable Z over the grid's first two swept axes
    /// (repeatable): one per value of any further swept axis, OUT.Z.KEY=VALUE.csv.
    #[arg(long, value_name = "Z")]
    pub heatmap: Vec<String>,
    /// Hold parameter KEY at the grid value nearest VALUE in the --heatmap matrices and the
    /// --png map (repeatable).
    #[arg(long = "where", value_name = "KEY=VALUE")]
    pub wheres: Vec<Where>,
    /// Finish the unfinished scan of the same grid into the same --out, keeping its rows (on
    /// the backend, adapter and precision that computed them); a finished scan whose CSV
    /// matches its manifest is left as it is.
    #[arg(long)]
    pub resume: bool,
    /// With --resume: go on even on another backend, adapter or precision than the rows
    /// already computed; the manifest records which rows came from which.
    #[arg(long, requires = "resume")]
    pub allow_mixed: bool,
    /// Seconds between progress lines when stderr is not a terminal (a log file, a batch
    /// job); a terminal gets a progress bar.
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0, value_parser = positive_seconds)]
    pub progress_interval: f64,
    /// Compute part I of N contiguous parts of the grid (0 <= I < N); join them with
    /// `gyroscan merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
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
    /// Shard tables (CSV or Parquet) of one grid, each with its manifest beside it, in any
    /// order.
    #[arg(required = true, value_name = "SHARD.csv")]
    pub shards: Vec<PathBuf>,
    /// The merged table (CSV or Parquet, by --format or its extension); its manifest goes
    /// beside it.
    #[arg(long, value_name = "FILE.csv")]
    pub out: PathBuf,
    #[command(flatten)]
    pub format: FormatArgs,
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
    #[command(flatten)]
    pub adapter: AdapterArgs,
    /// Also write the comparison as one JSON document to FILE.json (deviations, tolerances,
    /// the points that differ, the verdict), written on FAIL too.
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Rings per batch of the fixed workload.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u64).range(64..=16_777_216))]
    pub rings: u64,
    /// Drive periods per ring (half transient, half measured; at least 4, so that two are
    /// measured).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(4..=100_000))]
    pub periods: u64,
    #[command(flatten)]
    pub adapter: AdapterArgs,
    /// Skip the CPU backend.
    #[arg(long)]
    pub no_cpu: bool,
    /// Ring sizes to time (repeatable) [default: 3 and 8].
    #[arg(long = "n", value_name = "N", value_parser = clap::value_parser!(u64).range(2..=1024))]
    pub ns: Vec<u64>,
    /// Print the results as one JSON document on stdout (device, adapter, driver, precision,
    /// N, rings, ring-steps/s, seconds) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write that JSON document to FILE.json instead of stdout (implies --json).
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
    /// GPU batches in flight at once: 2 overlaps one batch's upload, read-back and reduction
    /// with the device's work on the next; 1 runs them in turn (to measure what the overlap
    /// gains). The rows are the same either way.
    #[arg(long, value_name = "1|2", default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=2))]
    pub in_flight: u64,
}

/// `--progress-interval`: a finite number of seconds above 0.
fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "`{s}`: give the seconds between progress lines as a number above 0, e.g. 30"
        )),
    }
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Scan(args) => scan::run(args),
        Command::Validate(args) => validate::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Boundary(args) => boundary::run(args),
        Command::Continue(args) => continuation::run(args),
        Command::Merge(args) => merge::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Response(args) => response::run(args),
        Command::Equilibria(args) => equilibria::run(args),
        Command::Trace(args) => trace::run(args),
    }
}

/// The grid file at `path` (the embedded default without one), with its name for messages.
fn read_grid(path: Option<&Path>) -> Result<(String, Grid), Error> {
    let (name, text) = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| Error::Usage(format!("cannot read grid file {}: {e}", p.display())))?;
            let name = embed::EMBEDDED.get().and_then(|e| e.name_of(p));
            (name.unwrap_or_else(|| p.display().to_string()), text)
        }
        None => {
            ("(embedded default: examples/adlambda.toml)".to_string(), DEFAULT_GRID.to_string())
        }
    };
    let grid =
        Grid::from_toml(&text).map_err(|source| Error::Grid { path: name.clone(), source })?;
    Ok((name, grid))
}

/// The default output of a command on a grid file: its name with `suffix` (`.csv`,
/// `.boundary.csv`, …) in the current directory; `adlambda` for the embedded default grid.
/// The JSON beside the CSV `out` (its manifest or provenance): `out` with the extension `.json`,
/// which must not be `out` itself.
fn record_path(out: &Path) -> Result<PathBuf, Error> {
    let json = crate::output::manifest::Manifest::path_for(out);
    if json == out {
        return Err(Error::Usage(format!(
            "--out {}: the run's JSON record goes beside the CSV, under its name with .json; give the CSV another extension, such as .csv",
            out.display()
        )));
    }
    Ok(json)
}

/// Check the CSV `out` of a command that reads `grid` and its JSON record beside it before any
/// work: neither is the grid file, both can be written. The record's path.
fn outputs_of_grid(grid: &Path, out: &Path) -> Result<PathBuf, Error> {
    if same_file(grid, out) {
        return Err(Error::Usage(format!("--out {} would overwrite the grid file", out.display())));
    }
    let record = record_path(out)?;
    if same_file(grid, &record) {
        return Err(Error::Usage(format!(
            "--out {}: its JSON record would overwrite the grid file",
            out.display()
        )));
    }
    check_outputs(&[out, &record])?;
    Ok(record)
}

fn default_out(grid: Option<&Path>, suffix: &str) -> PathBuf {
    let stem = grid
        .and_then(|g| g.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "adlambda".to_string());
    PathBuf::from(format!("{stem}{suffix}"))
}
