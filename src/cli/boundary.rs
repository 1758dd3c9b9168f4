//! `gyroscan boundary`: the pitchfork locus λ_c of a grid.

use std::time::Instant;

use super::{default_out, read_grid, BoundaryArgs};
use crate::boundary::{locus, BoundaryError};
use crate::error::Error;
use crate::grid::Param;
use crate::output::csv::LongCsv;
use crate::output::manifest::Provenance;
use crate::output::{write_all, Output};

pub fn run(args: BoundaryArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    let out = args.out.clone().unwrap_or_else(|| default_out(Some(&args.grid), ".boundary.csv"));
    let record = super::outputs_of_grid(&args.grid, &out)?;
    let backend = args.device.open(args.quiet)?;
    let start = Instant::now();
    let (others, rows) = crate::backend::cpu::pool(args.device.adapter.threads())?
        .install(|| locus(&grid, backend.as_ref()))
        .map_err(|e| match e {
            BoundaryError::Grid(source) => Error::Grid { path: name.clone(), source },
            BoundaryError::Device(e) => e,
        })?;
    let table = crate::boundary::table(&others, &rows);
    let provenance = Provenance::of_grid("boundary", &name, &grid, &out, &[Param::Lambda]);
    let outputs: Vec<Box<dyn Output>> =
        vec![Box::new(LongCsv { path: out.clone() }), Box::new((record.clone(), provenance))];
    write_all(&outputs, &grid, &table)?;
    if !args.quiet {
        for w in backend.warnings() {
            eprintln!("gyroscan: warning: {w}");
        }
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
        eprintln!("gyroscan: wrote {} and {}", out.display(), record.display());
    }
    Ok(())
}
