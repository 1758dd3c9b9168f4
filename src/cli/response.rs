//! `gyroscan response`: the averaged branches of one gyroscope, and with `--sweeps` the
//! simulated sweeps beside them.

use std::time::Instant;

use super::{default_out, read_grid, ResponseArgs};
use crate::error::{Error, GridError};
use crate::output::manifest::Provenance;
use crate::output::{write_all, Output};

pub fn run(args: ResponseArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    crate::analyses::response::check(&grid).map_err(|(key, message)| Error::Grid {
        path: name.clone(),
        source: GridError::key(key, message),
    })?;
    let (format, out) = args.format.resolve(args.out.as_deref(), |ext| {
        default_out(Some(&args.grid), &format!(".response.{ext}"))
    })?;
    let record = super::outputs_of_grid(&args.grid, &out)?;
    let start = Instant::now();
    let backend = if args.sweeps { Some(args.device.open(&grid, args.quiet)?) } else { None };
    let table = crate::analyses::response::table(&grid, backend.as_deref())?;
    let provenance = Provenance::of_grid("response", &name, &grid, &out, &[]);
    let outputs: Vec<Box<dyn Output>> = vec![
        format.long_table(&out, provenance.metadata()),
        Box::new((record.clone(), provenance)),
    ];
    write_all(&outputs, &grid, &table)?;
    if !args.quiet {
        if let Some(b) = &backend {
            for w in b.warnings() {
                eprintln!("gyroscan: warning: {w}");
            }
        }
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
        eprintln!("gyroscan: wrote {} and {}", out.display(), record.display());
    }
    Ok(())
}
