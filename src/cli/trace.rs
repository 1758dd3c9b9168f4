//! `gyroscan trace`: one point's waveforms and the spectrum of its sense output.

use super::{check_outputs, default_out, read_grid, TraceArgs};
use crate::atomic::Staged;
use crate::error::Error;
use crate::output::csv::write_table;
use crate::output::picture::{render_trace, Format, Waveforms};
use crate::output::slice::{axis_cells, point_index};

pub fn run(args: TraceArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(Some(&args.grid))?;
    let point = match args.point {
        Some(k) => k as usize,
        None => {
            let slice = super::slice(&grid, &args.wheres)?;
            if let Some(&k) = slice.free.first() {
                return Err(Error::Usage(format!(
                    "trace one point: give --point K, or --where for every swept axis (`{}` takes {})",
                    grid.axes[k].param.key(),
                    axis_cells(&grid, k).join(", ")
                )));
            }
            if !args.quiet {
                for n in &slice.notes {
                    eprintln!("gyroscan: --where {n}");
                }
            }
            let mut index = vec![0; grid.axes.len()];
            for &(k, i) in &slice.fixed {
                index[k] = i;
            }
            point_index(&grid, &index)
        }
    };
    let periods = args.periods.unwrap_or(10.min(grid.plan.measure_periods));
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_out(Some(&args.grid), &format!(".trace.{point}.csv")));
    let spectrum = out.with_extension("spectrum.csv");
    let picture = args.picture.clone().unwrap_or_else(|| out.with_extension("png"));
    Format::of(&picture).map_err(|m| Error::Usage(format!("--picture {m}")))?;
    if [&out, &spectrum].contains(&&picture) {
        return Err(Error::Usage(format!(
            "--picture {} is one of the CSVs; choose another path",
            picture.display()
        )));
    }
    check_outputs(&[&out, &spectrum, &picture])?;
    let t = crate::analyses::trace::trace(&grid, point, periods)
        .map_err(|m| Error::Usage(format!("--point/--periods: {m}")))?;
    let mut staged = Staged::new();
    staged.write(&out, |w| write_table(&t.table(), w))?;
    staged.write(&spectrum, |w| write_table(&t.spectrum(), w))?;
    let waveforms = Waveforms {
        time: &t.time,
        x: &t.x,
        y: &t.y,
        title: format!(
            "point {point} of {name}: the last {periods} periods, w_d = {} rad/s",
            crate::output::cell(t.drive_frequency)
        ),
    };
    render_trace(&waveforms, None, None, &staged.temp_for(&picture))?;
    staged.commit()?;
    if !args.quiet {
        eprintln!(
            "gyroscan trace: grid {name}: point {point}, {} samples over {periods} periods, amp_x_1 = {:e} m, status {}",
            t.time.len(),
            t.row.amp_x[0],
            t.row.status.name()
        );
        eprintln!("gyroscan: wrote {}", out.display());
        eprintln!("gyroscan: wrote {}", spectrum.display());
        eprintln!("gyroscan: wrote {}", picture.display());
    }
    Ok(())
}
