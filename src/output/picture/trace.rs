//! The waveforms of `gyroscan trace`: x_j(t) above, y_j(t) below, one line per gyroscope.

use std::path::Path;

use plotters::prelude::*;

use super::axis::linear_label;
use super::{drawable, on_backend, register_font, Px, HEIGHT, WIDTH};
use crate::error::Error;

/// One recorded trajectory, as drawn.
pub struct Waveforms<'a> {
    /// Time of each sample (s).
    pub time: &'a [f64],
    /// x_j and y_j (m) of each sample: `x[sample][j]`.
    pub x: &'a [Vec<f64>],
    pub y: &'a [Vec<f64>],
    pub title: String,
}

/// Colours of gyroscopes 1, 2, … (the Okabe–Ito set, which reads in grey too).
const LINES: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

/// Draw `w` into `out` (PNG, SVG or PDF by its extension), `size` pixels at 96 dpi, scaled to
/// `dpi` for a PNG.
pub fn render_trace(
    w: &Waveforms,
    size: Option<(u32, u32)>,
    dpi: Option<u32>,
    out: &Path,
) -> Result<(), Error> {
    let (Some(&t0), Some(&t1)) = (w.time.first(), w.time.last()) else {
        return Err(Error::Usage("trace: no samples to draw".into()));
    };
    if !drawable(t0, t1) {
        return Err(Error::Usage("trace: the samples span no time to draw".into()));
    }
    register_font();
    let px = Px(dpi.map_or(1.0, |d| d as f64 / 96.0));
    let size = px.size(size.unwrap_or((WIDTH, HEIGHT)));
    on_backend!(out, size, dpi, |root| draw_on(&root, w, (t0, t1), px))
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    w: &Waveforms,
    (t0, t1): (f64, f64),
    px: Px,
) -> Result<(), Error>
where
    DB::ErrorType: 'static,
{
    let draw = |e: &dyn std::fmt::Display| Error::Backend(format!("cannot draw the trace: {e}"));
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let area = root.titled(&w.title, px.font(20)).map_err(|e| draw(&e))?;
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
    for (part, values, axis) in [(&top, w.x, "x"), (&bottom, w.y, "y")] {
        let n = values.first().map_or(0, Vec::len);
        let finite = values.iter().flatten().filter(|v| v.is_finite());
        let m = finite.fold(0.0_f64, |m, v| m.max(v.abs()));
        let m = if m > 0.0 && m < 1e300 { 1.05 * m } else { 1.0 };
        let mut chart = ChartBuilder::on(part)
            .margin(px.n(10))
            .margin_right(px.n(30))
            .x_label_area_size(px.n(44))
            .y_label_area_size(px.n(90))
            .build_cartesian_2d(t0..t1, -m..m)
            .map_err(|e| draw(&e))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("t (s)")
            .y_desc(format!("{axis}_j (m)"))
            .x_label_formatter(&|v| linear_label(*v, t0, t1))
            .y_label_formatter(&|v| linear_label(*v, -m, m))
            .label_style(px.font(14))
            .axis_desc_style(px.font(16))
            .draw()
            .map_err(|e| draw(&e))?;
        for j in 0..n {
            let color = LINES[j % LINES.len()];
            let points = w.time.iter().zip(values).map(|(&t, v)| (t, v[j]));
            chart
                .draw_series(LineSeries::new(points, color.stroke_width(px.n(2))))
                .map_err(|e| draw(&e))?
                .label(format!("{axis}_{}", j + 1))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + px.i(18), y)], color.stroke_width(px.n(2)))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(px.font(13))
            .draw()
            .map_err(|e| draw(&e))?;
    }
    root.present().map_err(|e| draw(&e))
}
