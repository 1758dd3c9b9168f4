//! `gyroscan boundary`: the locus where the synchronized state loses stability (λ_c, or the
//! critical value of another parameter) for every row of a grid.

use std::time::Instant;

use super::{default_out, read_grid, BoundaryArgs};
use crate::analyses::boundary::{locus_along, BoundaryError};
use crate::error::Error;
use crate::grid::Param;
use crate::output::manifest::Provenance;
use crate::output::{write_all, Output};

pub fn run(args: BoundaryArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    let param = match Param::from_key(&args.along) {
        Some(Param::N | Param::Coupling) | None => {
            return Err(Error::Usage(format!(
                "--along {}: give a continuous model parameter (lambda, A_d, Omega_z, drive_frequency, …)",
                args.along
            )))
        }
        Some(p) => p,
    };
    let (format, out) = args.format.resolve(args.out.as_deref(), |ext| {
        default_out(Some(&args.grid), &format!(".boundary.{ext}"))
    })?;
    let record = super::outputs_of_grid(&args.grid, &out)?;
    let backend = args.device.open(&grid, args.quiet)?;
    let start = Instant::now();
    let (others, rows) = crate::engine::backend::cpu::pool(args.device.adapter.threads())?
        .install(|| locus_along(&grid, param, backend.as_ref()))
        .map_err(|e| match e {
            BoundaryError::Grid(source) => Error::Grid { path: name.clone(), source },
            BoundaryError::Device(e) => e,
        })?;
    let table = crate::analyses::boundary::table_along(param, &others, &rows);
    let provenance = Provenance::of_grid("boundary", &name, &grid, &out, &[param]);
    let outputs: Vec<Box<dyn Output>> = vec![
        format.long_table(&out, provenance.metadata()),
        Box::new((record.clone(), provenance)),
    ];
    write_all(&outputs, &grid, &table)?;
    if !args.quiet {
        for w in backend.warnings() {
            eprintln!("gyroscan: warning: {w}");
        }
        eprintln!(
            "gyroscan boundary: grid {name}: {} rows, tolerance {:e} in {}, {:.2} s, multipliers on {}",
            rows.len(),
            grid.boundary_tolerance,
            param.key(),
            start.elapsed().as_secs_f64(),
            backend.describe()
        );
        for c in rows.iter().take(5) {
            let key = param.key();
            let estimate = match param {
                Param::Lambda => format!(" (linear estimate {:.7})", c.linear_estimate),
                _ => String::new(),
            };
            eprintln!(
                "  {:?}: {key}_c = {}{estimate}, {}",
                c.coords,
                crate::output::cell(c.lambda_c),
                c.kind.map_or(format!("no crossing in the {key} range"), |k| k.name().to_string())
            );
        }
        eprintln!("gyroscan: wrote {} and {}", out.display(), record.display());
    }
    Ok(())
}
