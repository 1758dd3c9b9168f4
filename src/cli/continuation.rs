//! `gyroscan continue`: branches of periodic orbits along one parameter (CPU, f64).

use std::time::Instant;

use rayon::prelude::*;

use super::{default_out, read_grid, ContinueArgs};
use crate::continuation::{branches, table, Settings};
use crate::error::{Error, GridError};
use crate::grid::Param;
use crate::output::csv::LongCsv;
use crate::output::manifest::Provenance;
use crate::output::picture::{render_branches, write_picture, PlotSpec};
use crate::output::slice::Where;
use crate::output::{axis_cell, write_all, Output};

pub fn run(args: ContinueArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    let bad = |m: String| Error::Grid { path: name.clone(), source: GridError::key("axes", m) };
    let param = Param::from_key(&args.along).ok_or_else(|| {
        Error::Usage(format!("--along {}: not a model parameter of the grid file", args.along))
    })?;
    let Some(k) = grid.axes.iter().position(|a| a.param == param) else {
        return Err(bad(format!(
            "has no `{}` axis: give it one whose ends bound the continuation (--along {})",
            args.along, args.along
        )));
    };
    if matches!(param, Param::N | Param::Coupling) || grid.axes[k].from == grid.axes[k].to {
        return Err(bad(format!(
            "`{}` must be a continuous parameter with two different ends to follow",
            args.along
        )));
    }
    if grid.has_noise() {
        return Err(bad("a noisy ring has no periodic orbits to follow: set noise_D = 0".into()));
    }
    let out = args.out.clone().unwrap_or_else(|| default_out(Some(&args.grid), ".branches.csv"));
    let record = super::outputs_of_grid(&args.grid, &out)?;
    let start = Instant::now();
    // One row per combination of the other axes: the points at the axis's first value.
    let rows: Vec<usize> =
        (0..grid.len()).filter(|&i| grid.point(i).coords[k] == grid.axes[k].from).collect();
    let axis = &grid.axes[k];
    let settings = Settings {
        max_branches: args.max_branches as usize,
        ..Settings::for_range((axis.to - axis.from).abs(), args.max_points as usize)
    };
    let threads = args.threads.map_or_else(rayon::current_num_threads, |t| t as usize);
    let found: Vec<(usize, Vec<crate::continuation::Branch>)> = crate::backend::cpu::pool(threads)?
        .install(|| rows.par_iter().map(|&i| (i, branches(&grid, i, param, settings))).collect());
    let table = table(&grid, param, &found);
    let mut provenance = Provenance::of_grid("continue", &name, &grid, &out, &[param]);
    provenance.notes = found
        .iter()
        .flat_map(|(_, bs)| bs.iter())
        .enumerate()
        .map(|(id, b)| format!("branch {id} (from the {} orbit): ended at {}", b.start, b.end))
        .collect();
    let outputs: Vec<Box<dyn Output>> = vec![
        Box::new(LongCsv { path: out.clone() }),
        Box::new((record.clone(), provenance.clone())),
    ];
    write_all(&outputs, &grid, &table)?;
    let picture = out.with_extension("png");
    if args.png {
        // The first row: each other axis at its first value.
        let first = grid.point(rows[0]);
        let wheres = grid
            .axes
            .iter()
            .zip(&first.coords)
            .filter(|(a, _)| a.param != param)
            .map(|(a, &v)| Where { key: a.param.key().into(), value: axis_cell(a.param, v) })
            .collect();
        let y = if grid.max_n() > 1 { "mean_x_2" } else { "mean_x_1" };
        let spec = PlotSpec { x: param.key().into(), y: y.into(), wheres, ..PlotSpec::default() };
        write_picture(&picture, |tmp| render_branches(&out, &spec, tmp).map(|_| ()))?;
    }
    if !args.quiet {
        let special =
            |t: &str| table.rows.iter().filter(|r| r.last().is_some_and(|c| c == t)).count();
        eprintln!(
            "gyroscan continue: grid {name}: {} rows, {} branches, {} points ({} BP, {} LP, {} PD, {} NS), {:.2} s on the CPU (f64)",
            found.len(),
            provenance.notes.len(),
            table.rows.len(),
            special("BP"),
            special("LP"),
            special("PD"),
            special("NS"),
            start.elapsed().as_secs_f64()
        );
        for n in &provenance.notes {
            eprintln!("  {n}");
        }
        match args.png {
            true => eprintln!(
                "gyroscan: wrote {}, {} and {}",
                out.display(),
                record.display(),
                picture.display()
            ),
            false => eprintln!("gyroscan: wrote {} and {}", out.display(), record.display()),
        }
    }
    Ok(())
}
