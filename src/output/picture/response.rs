//! A `gyroscan response` CSV drawn as resonance curves.

use std::path::Path;

use plotters::prelude::*;

use super::axis::linear_label;
use super::legend_and_present;
use super::{
    column, drawable, err, label, on_backend, read_csv, register_font, symbol, unique_sorted,
    PlotSpec, Px, HEIGHT, WIDTH,
};
use crate::error::Error;
use crate::output::response_csv as rc;

/// Whether a CSV header is that of `gyroscan response`.
pub fn is_response(header: &[String]) -> bool {
    rc::second_axis(header).is_some()
}

/// A `gyroscan response` CSV as resonance curves of column `y` (`r_x`, `r_y`, `theta_x` or
/// `theta_y`) over `drive_frequency`: averaged branches solid where stable and dashed where
/// not, saddle-nodes as black dots, the up-sweep as red circles and the down-sweep as blue
/// crosses. A CSV with a second axis is drawn at the value of it that `spec.wheres` choose
/// (the nearest one; the note says so when it is not exact).
pub fn render_response(
    csv: &Path,
    y: &str,
    spec: &PlotSpec,
    png: &Path,
) -> Result<Vec<String>, Error> {
    let (header, records) = read_csv(csv)?;
    let col = |name: &str| column(csv, &header, name);
    let second = rc::second_axis(&header).flatten().map(String::from);
    if let Some(w) = spec.wheres.iter().find(|w| Some(&w.key) != second.as_ref()) {
        let axes = second.as_deref().map_or("none".to_string(), |a| format!("`{a}`"));
        return Err(err(
            csv,
            format!(
                "{w}: `{}` is not the second axis of this response (its second axis: {axes})",
                w.key
            ),
        ));
    }
    let (cs, cw, cb, ck, cy, cst) = (
        col(rc::SOURCE)?,
        col(rc::DRIVE_FREQUENCY)?,
        col(rc::BRANCH)?,
        col(rc::KIND)?,
        col(y)?,
        col(rc::STABLE)?,
    );
    // With a second axis (column 1): the rows at the value chosen.
    let mut notes = Vec::new();
    let mut chosen = None;
    if let Some(axis) = &second {
        let param = crate::grid::Param::from_key(axis).expect("a response's second axis");
        let values = unique_sorted(records.iter().filter_map(|r| r[1].parse().ok()).collect());
        match spec.wheres.first() {
            None => {
                return Err(Error::NeedsWhere {
                    what: format!("plot {}", csv.display()),
                    axis: axis.clone(),
                    values: values
                        .iter()
                        .map(|&v| crate::output::shown(param, v, &values))
                        .collect(),
                })
            }
            Some(w) => {
                let (i, exact) = crate::output::slice::nearest(&values, param, &w.value)
                    .map_err(|m| err(csv, format!("{w}: {m}")))?;
                if !exact {
                    notes.push(format!(
                        "--where {w}: the nearest value in the CSV is {}",
                        crate::output::shown(param, values[i], &values)
                    ));
                }
                chosen = Some(values[i]);
            }
        }
    }
    // (source, branch, kind, w, y, stable)
    let mut rows: Vec<Row> = Vec::new();
    for rec in records.iter().filter(|r| chosen.is_none_or(|v| r[1].parse() == Ok(v))) {
        let num = |i: usize| rec[i].parse::<f64>().unwrap_or(f64::NAN);
        rows.push((
            rec[cs].to_string(),
            rec[cb].to_string(),
            rec[ck].to_string(),
            num(cw),
            num(cy),
            &rec[cst] == "true",
        ));
    }
    let finite = || rows.iter().filter(|r| r.3.is_finite() && r.4.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for r in finite() {
        (x0, x1, y0, y1) = (x0.min(r.3), x1.max(r.3), y0.min(r.4), y1.max(r.4));
    }
    if !drawable(x0, x1) || !drawable(y0.min(0.0), y1) {
        return Err(err(csv, "no finite points to draw"));
    }
    let y0 = if y.starts_with("r_") { 0.0 } else { y0 };
    let pad = 0.05 * (y1 - y0);
    register_font();
    let px = Px::of(spec);
    let size = px.size(spec.size.unwrap_or((WIDTH, HEIGHT)));
    let ranges = (x0, x1, y0, y1, pad);
    on_backend!(png, size, spec.dpi, |root| draw_curves(&root, &rows, y, spec, ranges, px))?;
    Ok(notes)
}

/// One row of a response CSV as drawn: source, branch, kind, w, y, stable.
type Row = (String, String, String, f64, f64, bool);

/// The curves of `rows` on `root`, in the ranges (x0, x1, y0, y1, pad) of w and y.
fn draw_curves<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    rows: &[Row],
    y: &str,
    spec: &PlotSpec,
    (x0, x1, y0, y1, pad): (f64, f64, f64, f64, f64),
    px: Px,
) -> Result<(), Error>
where
    DB::ErrorType: 'static,
{
    let draw = |e: &dyn std::fmt::Display| Error::Backend(format!("cannot draw the curves: {e}"));
    let finite = || rows.iter().filter(|r| r.3.is_finite() && r.4.is_finite());
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let mut chart = ChartBuilder::on(root)
        .margin(px.n(20))
        .margin_right(px.n(45))
        .x_label_area_size(px.n(50))
        .y_label_area_size(px.n(80))
        .caption(
            spec.title.clone().unwrap_or(format!("{y} over {}", symbol(rc::DRIVE_FREQUENCY))),
            px.font(22),
        )
        .build_cartesian_2d(x0..x1, (y0 - if y0 == 0.0 { 0.0 } else { pad })..(y1 + pad))
        .map_err(|e| draw(&e))?;
    let (ylo, yhi) = (y0, y1 + pad);
    chart
        .configure_mesh()
        .x_label_formatter(&|v| linear_label(*v, x0, x1))
        .y_label_formatter(&|v| linear_label(*v, ylo, yhi))
        .x_desc(label(rc::DRIVE_FREQUENCY))
        .y_desc(match y {
            rc::R_X | rc::R_Y => format!("{y} (m)"),
            _ => format!("{y} (rad)"),
        })
        .label_style(px.font(15))
        .draw()
        .map_err(|e| draw(&e))?;
    // Averaged branches, cut into runs of one stability.
    let mut runs: Vec<(bool, Vec<(f64, f64)>)> = Vec::new();
    let mut last_branch = String::new();
    for r in rows.iter().filter(|r| r.0 == rc::AVERAGED && r.2 == rc::POINT) {
        let continues = r.1 == last_branch && runs.last().is_some_and(|run| run.0 == r.5);
        if !continues {
            let mut points = Vec::new();
            // Join the new run to the end of the previous one of the same branch.
            if r.1 == last_branch {
                if let Some(p) = runs.last().and_then(|run| run.1.last()) {
                    points.push(*p);
                }
            }
            runs.push((r.5, points));
        }
        runs.last_mut().unwrap().1.push((r.3, r.4));
        last_branch = r.1.clone();
    }
    let line = BLACK.stroke_width(px.n(2));
    let (d3, d9) = (px.i(3), px.i(9));
    let (mut stable_named, mut unstable_named) = (false, false);
    for (stable, points) in runs {
        if stable {
            let s = chart.draw_series(LineSeries::new(points, line)).map_err(|e| draw(&e))?;
            if !std::mem::replace(&mut stable_named, true) {
                s.label("stable branch")
                    .legend(move |(x, y)| PathElement::new(vec![(x - d9, y), (x + d9, y)], line));
            }
        } else {
            let s = chart
                .draw_series(DashedLineSeries::new(points, px.n(6), px.n(5), line))
                .map_err(|e| draw(&e))?;
            if !std::mem::replace(&mut unstable_named, true) {
                s.label("unstable branch")
                    .legend(move |(x, y)| PathElement::new(vec![(x - d9, y), (x - d3, y)], line));
            }
        }
    }
    let saddles = finite()
        .filter(|r| r.2 == rc::SADDLE_NODE)
        .map(|r| Circle::new((r.3, r.4), px.n(4), BLACK.filled()));
    chart
        .draw_series(saddles)
        .map_err(|e| draw(&e))?
        .label("saddle-node")
        .legend(move |(x, y)| Circle::new((x, y), px.n(4), BLACK.filled()));
    let up = RGBColor(213, 94, 0);
    let down = RGBColor(0, 114, 178);
    chart
        .draw_series(
            finite()
                .filter(|r| r.0 == rc::SWEEP_UP)
                .map(|r| Circle::new((r.3, r.4), px.n(5), up.stroke_width(px.n(2)))),
        )
        .map_err(|e| draw(&e))?
        .label("sweep up")
        .legend(move |(x, y)| Circle::new((x, y), px.n(5), up.stroke_width(px.n(2))));
    chart
        .draw_series(
            finite()
                .filter(|r| r.0 == rc::SWEEP_DOWN)
                .map(|r| Cross::new((r.3, r.4), px.n(4), down.stroke_width(px.n(2)))),
        )
        .map_err(|e| draw(&e))?
        .label("sweep down")
        .legend(move |(x, y)| Cross::new((x, y), px.n(4), down.stroke_width(px.n(2))));
    legend_and_present(&mut chart, root, px, draw)
}
