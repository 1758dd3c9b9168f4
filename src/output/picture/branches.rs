//! A `gyroscan continue` CSV drawn as a bifurcation diagram: any column over any other (the
//! continued parameter and a mean or amplitude, as the paper draws them), each branch in its
//! own colour, solid where stable and dashed where not, its special points (BP, LP, PD, NS)
//! marked and labelled.

use std::path::Path;

use plotters::prelude::*;

use super::axis::linear_label;
use super::legend_and_present;
use super::{
    category_color, column, drawable, err, label, on_backend, read_csv, register_font,
    unique_sorted, PlotSpec, Px, HEIGHT, WIDTH,
};
use crate::error::Error;
use crate::grid::Param;

/// The first columns of a `gyroscan continue` CSV.
const LEAD: [&str; 3] = ["branch", "parent_branch", "start"];

/// Whether a CSV header is that of `gyroscan continue`.
pub fn is_branches(header: &[String]) -> bool {
    header.len() > 4 && header[..3] == LEAD && header.last().is_some_and(|h| h == "point_type")
}

/// One point as drawn: branch, x, y, stable, point type.
type Point = (usize, f64, f64, bool, String);

/// A branch for its legend entry: its number, how it started, its patterns with their counts.
type Legend = (usize, String, Vec<(String, usize)>);

/// The branches of `csv` (a `gyroscan continue` CSV) as column `spec.y` over `spec.x`. A CSV
/// with several rows of other axes is drawn at the values `spec.wheres` choose (the nearest;
/// the notes say so when not exact).
pub fn render_branches(csv: &Path, spec: &PlotSpec, out: &Path) -> Result<Vec<String>, Error> {
    let (header, records) = read_csv(csv)?;
    let col = |name: &str| column(csv, &header, name);
    let (cx, cy, cs, ct, cp) =
        (col(&spec.x)?, col(&spec.y)?, col("stable")?, col("point_type")?, col("pattern")?);
    // The other axes: the parameter columns between `start` and the continued one (the one
    // before mean_x_1).
    let continued = col("mean_x_1")? - 1;
    let others: Vec<usize> = (LEAD.len()..continued).collect();
    if let Some(w) = spec.wheres.iter().find(|w| !others.iter().any(|&i| header[i] == w.key)) {
        let names: Vec<&str> = others.iter().map(|&i| header[i].as_str()).collect();
        let axes = if names.is_empty() { "none".to_string() } else { names.join(", ") };
        return Err(err(csv, format!("{w}: `{}` is not an axis of these rows ({axes})", w.key)));
    }
    let mut notes = Vec::new();
    let mut chosen: Vec<(usize, f64)> = Vec::new();
    for &i in &others {
        let param = Param::from_key(&header[i]).ok_or_else(|| err(csv, "an unknown axis"))?;
        let values = unique_sorted(records.iter().filter_map(|r| r[i].parse().ok()).collect());
        if values.len() < 2 {
            continue;
        }
        let Some(w) = spec.wheres.iter().find(|w| w.key == header[i]) else {
            return Err(Error::NeedsWhere {
                what: format!("plot {}", csv.display()),
                axis: header[i].clone(),
                values: values.iter().map(|&v| crate::output::shown(param, v, &values)).collect(),
            });
        };
        let (k, exact) = crate::output::slice::nearest(&values, param, &w.value)
            .map_err(|m| err(csv, format!("{w}: {m}")))?;
        if !exact {
            notes.push(format!(
                "--where {w}: the nearest value in the CSV is {}",
                crate::output::shown(param, values[k], &values)
            ));
        }
        chosen.push((i, values[k]));
    }
    let mut points: Vec<Point> = Vec::new();
    // Each branch: its number, how it started, and how many of its points carry each pattern.
    let mut branches: Vec<Legend> = Vec::new();
    for r in &records {
        if !chosen.iter().all(|&(i, v)| r[i].parse() == Ok(v)) {
            continue;
        }
        let b: usize = r[0].parse().map_err(|_| err(csv, format!("branch `{}`", &r[0])))?;
        let num = |i: usize| r[i].parse::<f64>().unwrap_or(f64::NAN);
        points.push((b, num(cx), num(cy), &r[cs] == "true", r[ct].to_string()));
        if branches.last().is_none_or(|n| n.0 != b) {
            let start = match (&r[2], &r[1]) {
                ("BP", parent) => format!("from the BP of {parent}"),
                (start, _) => format!("the {start} orbit"),
            };
            branches.push((b, start, Vec::new()));
        }
        let patterns = &mut branches.last_mut().expect("a branch").2;
        match patterns.iter_mut().find(|(p, _)| p == &r[cp]) {
            Some(p) => p.1 += 1,
            None => patterns.push((r[cp].to_string(), 1)),
        }
    }
    // Named by the pattern most of its points carry (its first ones, next to the branch
    // point, may still read as the parent's).
    let names: Vec<(usize, String)> = branches
        .into_iter()
        .map(|(b, start, patterns)| {
            let most = patterns.into_iter().max_by_key(|p| p.1).map(|p| p.0).unwrap_or_default();
            (b, format!("branch {b}, {start}: {most}"))
        })
        .collect();
    let finite = || points.iter().filter(|p| p.1.is_finite() && p.2.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in finite() {
        (x0, x1, y0, y1) = (x0.min(p.1), x1.max(p.1), y0.min(p.2), y1.max(p.2));
    }
    if !drawable(x0, x1) {
        return Err(err(csv, format!("no range of {} to draw", spec.x)));
    }
    if !drawable(y0, y1) {
        // A column constant over every branch (the means of the synchronized orbit): a band
        // around it.
        let m = y0.abs().max(1e-12);
        (y0, y1) = (y0 - m, y1 + m);
    }
    register_font();
    let px = Px::of(spec);
    let size = px.size(spec.size.unwrap_or((WIDTH, HEIGHT)));
    let ranges = (x0, x1, y0, y1);
    on_backend!(out, size, spec.dpi, |root| draw(&root, &points, &names, spec, ranges, px))?;
    Ok(notes)
}

/// The branches of `points` on `root`, in the ranges (x0, x1, y0, y1).
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    points: &[Point],
    names: &[(usize, String)],
    spec: &PlotSpec,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
    px: Px,
) -> Result<(), Error>
where
    DB::ErrorType: 'static,
{
    let fail = |e: &dyn std::fmt::Display| Error::Backend(format!("cannot draw the branches: {e}"));
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let pad = 0.05 * (y1 - y0);
    let (ylo, yhi) = (y0 - pad, y1 + pad);
    let title = spec.title.clone().unwrap_or(format!(
        "branches of periodic orbits: {} over {}",
        super::symbol(&spec.y),
        super::symbol(&spec.x)
    ));
    let mut chart = ChartBuilder::on(root)
        .margin(px.n(20))
        .margin_right(px.n(45))
        .x_label_area_size(px.n(50))
        .y_label_area_size(px.n(90))
        .caption(title, px.font(22))
        .build_cartesian_2d(x0..x1, ylo..yhi)
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| linear_label(*v, x0, x1))
        .y_label_formatter(&|v| linear_label(*v, ylo, yhi))
        .x_desc(label(&spec.x))
        .y_desc(label(&spec.y))
        .label_style(px.font(15))
        .draw()
        .map_err(|e| fail(&e))?;
    let d9 = px.i(9);
    for (k, (b, name)) in names.iter().enumerate() {
        let colour = category_color(name, k);
        let line = colour.stroke_width(px.n(2));
        // Runs of one stability, each joined to the end of the one before.
        let mut runs: Vec<(bool, Vec<(f64, f64)>)> = Vec::new();
        for p in points.iter().filter(|p| p.0 == *b && p.1.is_finite() && p.2.is_finite()) {
            if runs.last().is_none_or(|r| r.0 != p.3) {
                let join = runs.last().and_then(|r| r.1.last().copied());
                runs.push((p.3, join.into_iter().collect()));
            }
            runs.last_mut().expect("a run").1.push((p.1, p.2));
        }
        for (i, (stable, run)) in runs.into_iter().enumerate() {
            let s = if stable {
                chart.draw_series(LineSeries::new(run, line)).map_err(|e| fail(&e))?
            } else {
                chart
                    .draw_series(DashedLineSeries::new(run, px.n(6), px.n(5), line))
                    .map_err(|e| fail(&e))?
            };
            if i == 0 {
                s.label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x - d9, y), (x + d9, y)], line));
            }
        }
    }
    // Special points: a black dot with its name.
    let special = points
        .iter()
        .filter(|p| ["BP", "LP", "PD", "NS"].contains(&p.4.as_str()))
        .filter(|p| p.1.is_finite() && p.2.is_finite());
    let font = px.font(14).into_font().color(&BLACK);
    let (r, dx, dy) = (px.n(5), px.i(7), px.i(-18));
    chart
        .draw_series(special.map(|p| {
            EmptyElement::at((p.1, p.2))
                + Circle::new((0, 0), r, BLACK.filled())
                + Text::new(p.4.clone(), (dx, dy), font.clone())
        }))
        .map_err(|e| fail(&e))?;
    legend_and_present(&mut chart, root, px, fail)
}
