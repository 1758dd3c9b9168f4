//! `gyroscan continue`: branches of periodic orbits along one parameter, and the curves of their
//! branch points and folds in two (`--locus`).

use std::time::Instant;

use rayon::prelude::*;

use super::{default_out, read_grid, ContinueArgs};
use crate::analyses::continuation::{
    branches, branches_on, follow_fold, follow_locus, locus_table, table, Branch, Locus, PointType,
    Settings,
};
use crate::engine::backend::Integrator;
use crate::engine::orbit::{Batcher, Seat};
use crate::error::{Error, GridError};
use crate::grid::{Grid, Param};
use crate::output::manifest::Provenance;
use crate::output::picture::{render_branches, write_picture, PlotSpec};
use crate::output::slice::Where;
use crate::output::{axis_cell, write_all, Output};

pub fn run(args: ContinueArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    let bad = |m: String| Error::Grid { path: name.clone(), source: GridError::key("axes", m) };
    let (param, k) = continuous_axis(&grid, &bad, "--along", &args.along)?;
    if grid.has_noise() {
        return Err(bad("a noisy ring has no periodic orbits to follow: set noise_D = 0".into()));
    }
    if let Some(key) = &args.locus {
        let (param2, k2) = continuous_axis(&grid, &bad, "--locus", key)?;
        if param2 == param {
            return Err(Error::Usage(format!(
                "--locus {key}: the second parameter of the locus must differ from --along"
            )));
        }
        if args.png {
            return Err(Error::Usage(
                "--png draws the branches of one parameter; a locus is drawn over a map with `gyroscan plot --boundary`".into(),
            ));
        }
        return run_locus(&args, &name, &grid, (param, k), (param2, k2));
    }
    let (format, out) = args.format.resolve(args.out.as_deref(), |ext| {
        default_out(Some(&args.grid), &format!(".branches.{ext}"))
    })?;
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
    let backend = args.device.open(&grid, args.quiet)?;
    let threads = args.device.adapter.threads();
    let (found, batched) = match backend.device().kind() {
        "cpu" => {
            let found: Vec<(usize, Vec<Branch>)> = crate::engine::backend::cpu::pool(threads)?
                .install(|| {
                    rows.par_iter().map(|&i| (i, branches(&grid, i, param, settings))).collect()
                });
            (found, None)
        }
        _ => {
            let (found, batches) = on_batches(&*backend, &grid, &rows, param, settings)?;
            (found, Some(batches))
        }
    };
    let table = table(&grid, param, &found);
    let mut provenance = Provenance::of_grid("continue", &name, &grid, &out, &[param]);
    provenance.notes = found
        .iter()
        .flat_map(|(_, bs)| bs.iter())
        .enumerate()
        .map(|(id, b)| format!("branch {id} (from the {} orbit): ended at {}", b.start, b.end))
        .collect();
    let outputs: Vec<Box<dyn Output>> = vec![
        format.long_table(&out, provenance.metadata()),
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
        let on = match batched {
            None => "on the CPU (f64)".to_string(),
            Some((count, largest)) => format!(
                "the Jacobians on {} in {count} batches of up to {largest} rows, the residuals on the CPU (f64)",
                backend.describe()
            ),
        };
        eprintln!(
            "gyroscan continue: grid {name}: {} rows, {} branches, {} points ({} BP, {} LP, {} PD, {} NS), {:.2} s, {on}",
            found.len(),
            provenance.notes.len(),
            table.rows.len(),
            special("BP"),
            special("LP"),
            special("PD"),
            special("NS"),
            start.elapsed().as_secs_f64()
        );
        for w in backend.warnings() {
            eprintln!("gyroscan: warning: {w}");
        }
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

/// The axis of `key` (given as `flag`): a continuous parameter with two different ends.
fn continuous_axis(
    grid: &Grid,
    bad: &dyn Fn(String) -> Error,
    flag: &str,
    key: &str,
) -> Result<(Param, usize), Error> {
    let param = Param::from_key(key).ok_or_else(|| {
        Error::Usage(format!("{flag} {key}: not a model parameter of the grid file"))
    })?;
    let Some(k) = grid.axes.iter().position(|a| a.param == param) else {
        return Err(bad(format!(
            "has no `{key}` axis: give it one whose ends bound the continuation ({flag} {key})"
        )));
    };
    if matches!(param, Param::N | Param::Coupling) || grid.axes[k].from == grid.axes[k].to {
        return Err(bad(format!(
            "`{key}` must be a continuous parameter with two different ends to follow"
        )));
    }
    Ok((param, k))
}

/// `continue --locus PARAM2`: the branch points of every branch of each row, at PARAM2's first
/// value, continued in (PARAM, PARAM2) across PARAM2's range.
fn run_locus(
    args: &ContinueArgs,
    name: &str,
    grid: &Grid,
    (param, k): (Param, usize),
    (param2, k2): (Param, usize),
) -> Result<(), Error> {
    if args.device.backend == super::BackendArg::Gpu && !args.quiet {
        eprintln!("gyroscan: --locus follows its curves on the CPU threads (f64); --backend gpu is not used for them");
    }
    let (format, out) = args.format.resolve(args.out.as_deref(), |ext| {
        default_out(Some(&args.grid), &format!(".locus.{ext}"))
    })?;
    let record = super::outputs_of_grid(&args.grid, &out)?;
    let start = Instant::now();
    let (a, a2) = (&grid.axes[k], &grid.axes[k2]);
    let rows: Vec<usize> = (0..grid.len())
        .filter(|&i| grid.point(i).coords[k] == a.from && grid.point(i).coords[k2] == a2.from)
        .collect();
    let settings = Settings {
        max_branches: args.max_branches as usize,
        ..Settings::for_range((a.to - a.from).abs(), args.max_points as usize)
    };
    let others: Vec<usize> =
        (0..grid.axes.len()).filter(|&j| grid.axes[j].param != param && j != k2).collect();
    let threads = args.device.adapter.threads();
    let found: Vec<(Vec<f64>, Vec<Locus>)> =
        crate::engine::backend::cpu::pool(threads)?.install(|| {
            rows.par_iter()
                .map(|&i| {
                    let point = grid.point(i);
                    let bs = branches(grid, i, param, settings);
                    let base = &point.model;
                    // Each special point once: a fold curve that runs through a cusp comes back as
                    // the other fold of the same branch, whose curve it then already is.
                    let mut loci: Vec<Locus> = Vec::new();
                    for (j, b) in bs.iter().enumerate() {
                        for p in b
                            .points
                            .iter()
                            .filter(|p| matches!(p.point_type, PointType::Bp | PointType::Lp))
                        {
                            let on = |l: &Locus| {
                                l.points.iter().any(|x| {
                                    x.q == a2.from && (x.p - p.param).abs() <= 1e-7 * p.param.abs()
                                })
                            };
                            if loci.iter().any(on) {
                                continue;
                            }
                            let follow = match p.point_type {
                                PointType::Lp => follow_fold,
                                _ => follow_locus,
                            };
                            loci.push(follow(
                                base,
                                &grid.plan,
                                (param, param2),
                                (j, b),
                                p,
                                ((a.from, a.to), (a2.from, a2.to)),
                                args.max_points as usize,
                            ));
                        }
                    }
                    (others.iter().map(|&j| point.coords[j]).collect(), loci)
                })
                .collect()
        });
    let other_params: Vec<Param> = others.iter().map(|&j| grid.axes[j].param).collect();
    let table = locus_table(&other_params, (param, param2), &found);
    let mut provenance = Provenance::of_grid("continue", name, grid, &out, &[param]);
    provenance.notes = found
        .iter()
        .flat_map(|(_, ls)| ls.iter())
        .enumerate()
        .map(|(id, l)| {
            format!("curve {id} (the {} of branch {}): ended at {}", l.kind, l.branch, l.end)
        })
        .collect();
    let outputs: Vec<Box<dyn Output>> = vec![
        format.long_table(&out, provenance.metadata()),
        Box::new((record.clone(), provenance.clone())),
    ];
    write_all(&outputs, grid, &table)?;
    if !args.quiet {
        eprintln!(
            "gyroscan continue: grid {name}: {} rows, {} curves of special points in ({}, {}), {} points, {:.2} s on the CPU (f64)",
            found.len(),
            provenance.notes.len(),
            param.key(),
            param2.key(),
            table.rows.len(),
            start.elapsed().as_secs_f64()
        );
        for n in &provenance.notes {
            eprintln!("  {n}");
        }
        eprintln!("gyroscan: wrote {} and {}", out.display(), record.display());
    }
    Ok(())
}

/// Each row's grid point and its branches.
type Found = Vec<(usize, Vec<Branch>)>;

/// Rows at once on the threads of this many.
const WAVE: usize = 256;

/// The branches of `rows`, every row on a thread of its own (in waves of [`WAVE`]) and their
/// Newton steps' Jacobians batched on `backend`; with the number of batches and the largest.
fn on_batches(
    backend: &dyn Integrator,
    grid: &Grid,
    rows: &[usize],
    param: Param,
    settings: Settings,
) -> Result<(Found, (usize, usize)), Error> {
    let mut found = Vec::with_capacity(rows.len());
    let (mut count, mut largest) = (0, 0);
    for wave in rows.chunks(WAVE) {
        let batcher = Batcher::new(backend, &grid.plan, wave.len());
        let part: Vec<(usize, Vec<Branch>)> = std::thread::scope(|s| {
            let handles: Vec<_> = wave
                .iter()
                .map(|&i| {
                    let b = &batcher;
                    s.spawn(move || {
                        let _seat = Seat(b);
                        (i, branches_on(grid, i, param, settings, Some(b)))
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("a row's thread")).collect()
        });
        let ((c, l), error) = batcher.finish();
        if let Some(e) = error {
            return Err(e);
        }
        (count, largest) = (count + c, largest.max(l));
        found.extend(part);
    }
    Ok((found, (count, largest)))
}
