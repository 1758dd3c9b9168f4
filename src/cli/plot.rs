//! `gyroscan plot`: a scan's CSV as a map, a response CSV as resonance curves, a continue CSV
//! as a bifurcation diagram.

use std::path::Path;

use super::PlotArgs;
use crate::atomic::same_file;
use crate::error::Error;
use crate::output::picture::{self, write_picture, PlotSpec};

/// Draw with `render` into the picture `out` (nothing left behind when it fails) and print its
/// notes unless `quiet`.
fn draw(
    out: &Path,
    quiet: bool,
    render: impl FnOnce(&Path) -> Result<Vec<String>, Error>,
) -> Result<(), Error> {
    let mut notes = Vec::new();
    write_picture(out, |tmp| {
        notes = render(tmp)?;
        Ok(())
    })
    .map_err(super::flags)?;
    if !quiet {
        for n in notes {
            eprintln!("gyroscan: {n}");
        }
    }
    Ok(())
}

pub fn run(args: PlotArgs) -> Result<(), Error> {
    // A response CSV is drawn as resonance curves of --y over drive_frequency, a scan's as a
    // map of --z.
    let header = crate::output::csv::read_header(&args.csv).unwrap_or_default();
    // A refined map's CSV holds only the points it computed, at several spacings.
    if header.iter().any(|h| h == "level") && header.iter().any(|h| h.starts_with("i_")) {
        return Err(Error::Usage(format!(
            "{} is a refined map (its rows are the points computed at every level, not a lattice): `gyroscan scan --grid GRID --png` (or `--heatmap COLUMN`) draws it at its finest lattice as it computes it",
            args.csv.display()
        )));
    }
    let response = picture::is_response(&header);
    let branches = picture::is_branches(&header);
    let column = if response || branches { &args.y } else { &args.z };
    let out = args.out.clone().unwrap_or_else(|| args.csv.with_extension(format!("{column}.png")));
    picture::Format::of(&out).map_err(|m| Error::Usage(format!("--out {m}")))?;
    picture::check_dpi(args.dpi, &out).map_err(|m| Error::Usage(format!("--dpi {m}")))?;
    if same_file(&args.csv, &out) {
        return Err(Error::Usage(format!(
            "--out {} is the CSV itself; choose another path",
            out.display()
        )));
    }
    if branches {
        let spec = PlotSpec {
            x: args.x,
            y: args.y,
            title: args.title,
            size: args.size,
            dpi: args.dpi,
            wheres: args.wheres,
            ..PlotSpec::default()
        };
        draw(&out, args.quiet, |tmp| picture::render_branches(&args.csv, &spec, tmp))?;
    } else if response {
        if args.x != "drive_frequency" {
            return Err(Error::Usage(format!(
                "--x {}: a response CSV is drawn over drive_frequency",
                args.x
            )));
        }
        if args.log {
            return Err(Error::Usage(
                "--log: response curves are drawn on linear axes; drop --log".into(),
            ));
        }
        let spec = PlotSpec {
            title: args.title,
            size: args.size,
            dpi: args.dpi,
            wheres: args.wheres,
            ..PlotSpec::default()
        };
        draw(&out, args.quiet, |tmp| picture::render_response(&args.csv, &args.y, &spec, tmp))?;
    } else {
        let spec = PlotSpec {
            x: args.x,
            y: args.y,
            z: args.z,
            log: args.log,
            boundary: args.boundary,
            wheres: args.wheres,
            title: args.title,
            size: args.size,
            dpi: args.dpi,
            model: None,
        };
        draw(&out, args.quiet, |tmp| picture::render(&args.csv, &spec, tmp).map(|r| r.notes))?;
    }
    if !args.quiet {
        eprintln!("gyroscan: wrote {}", out.display());
    }
    Ok(())
}
