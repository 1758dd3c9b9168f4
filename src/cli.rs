//! Command line: `gyroscan scan`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Parser, Subcommand};

use crate::backend::{self, BackendChoice};
use crate::error::Error;
use crate::grid::{Grid, DEFAULT_GRID};
use crate::output::csv::{HeatmapCsv, LongCsv};
use crate::output::{Output, Pending, Table};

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
}

#[derive(Args, Debug)]
pub struct ScanArgs {
    /// Grid file (TOML); without it, the embedded default grid (examples/adlambda.toml).
    #[arg(long, value_name = "FILE")]
    pub grid: Option<PathBuf>,
    /// Output CSV [default: the grid file's name with .csv, in the current directory].
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// Where to integrate.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// CPU threads [default: all cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub threads: Option<u32>,
    /// Also write the matrix CSV of observable Z over a 2-axis grid (repeatable).
    #[arg(long, value_name = "Z")]
    pub heatmap: Vec<String>,
    /// Print nothing on stderr but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Scan(args) => scan(args),
    }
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

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

fn scan(args: ScanArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(args.grid.as_deref())?;
    let out = args.out.clone().unwrap_or_else(|| default_out(args.grid.as_deref()));
    if let Some(g) = &args.grid {
        if same_file(g, &out) {
            return Err(Error::Usage(format!(
                "--out {} is the grid file itself; choose another output path",
                out.display()
            )));
        }
    }
    let mut outputs: Vec<Box<dyn Output>> = vec![Box::new(LongCsv { path: out.clone() })];
    for z in &args.heatmap {
        outputs.push(Box::new(HeatmapCsv::new(&out, &grid, z)?));
    }
    let backend = backend::select(args.backend)?;
    let threads = args.threads.map(|t| t as usize).unwrap_or_else(rayon::current_num_threads);
    let pending = Pending::open(&outputs)?;

    let points = grid.len();
    let plan = &grid.integration;
    let ring_steps = points as f64
        * (plan.transient_periods + plan.measure_periods) as f64
        * plan.steps_per_period as f64;
    if !args.quiet {
        eprintln!(
            "gyroscan: grid {name}: {points} points, N = {}, {:.3e} ring-steps, on {}",
            grid.base.n,
            ring_steps,
            backend.describe(threads)
        );
    }
    let start = Instant::now();
    let results = backend.run(&grid, 0..points, threads)?;
    let secs = start.elapsed().as_secs_f64();
    let table = Table::new(&grid, &results);
    pending.write_all(&outputs, &grid, &table)?;
    if !args.quiet {
        let diverged =
            results.iter().filter(|o| o.status != crate::observables::Status::Ok).count();
        eprintln!(
            "gyroscan: {points} points in {secs:.2} s ({:.3e} ring-steps/s), {diverged} diverged",
            ring_steps / secs.max(1e-9)
        );
        for o in &outputs {
            eprintln!("gyroscan: wrote {}", o.path().display());
        }
    }
    Ok(())
}
