//! PNG maps of a scan's long CSV (`gyroscan plot`, `scan --png`): one observable over two
//! axes as coloured cells, axes labelled with their units, a colour bar (or, for categories
//! such as `class`, a legend), and optionally the λ_c locus of `gyroscan boundary` on top.
//! Drawn with plotters on its bitmap backend; the font (DejaVu Sans) is bundled, so nothing of
//! the system's is needed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::response_csv as rc;
use crate::error::Error;
use crate::grid::Param;

/// What to draw.
#[derive(Clone, Debug)]
pub struct PlotSpec {
    pub x: String,
    pub y: String,
    pub z: String,
    /// Colour by log10(z) (numeric z only).
    pub log: bool,
    /// A `gyroscan boundary` CSV whose λ_c locus is drawn over the map.
    pub boundary: Option<PathBuf>,
}

/// Where the cells landed, for checking a picture against its CSV.
#[derive(Clone, Debug)]
pub struct Layout {
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// Pixel centre of cell (ix, iy), `centers[iy][ix]`.
    pub centers: Vec<Vec<(i32, i32)>>,
    /// Colour of each category, for categorical maps.
    pub legend: Vec<(String, RGBColor)>,
}

const WIDTH: u32 = 960;
const HEIGHT: u32 = 640;
const FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");
/// Cells without a value (NaN, or ≤ 0 on a log scale).
pub const MISSING: RGBColor = RGBColor(190, 190, 190);

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| ())
            .expect("the bundled font loads");
    });
}

/// Colours of the solution classes (the order of `Class::ALL`), then of other categories.
pub fn category_color(name: &str, k: usize) -> RGBColor {
    match name {
        "synchronized" => RGBColor(46, 139, 87),
        "split" => RGBColor(230, 159, 0),
        "traveling_wave" => RGBColor(86, 180, 233),
        "standing_wave" => RGBColor(0, 114, 178),
        "unlocked" => RGBColor(204, 121, 167),
        "other" => RGBColor(120, 120, 120),
        "diverged" => RGBColor(20, 20, 20),
        _ => {
            const MORE: [RGBColor; 6] = [
                RGBColor(228, 26, 28),
                RGBColor(55, 126, 184),
                RGBColor(77, 175, 74),
                RGBColor(152, 78, 163),
                RGBColor(255, 127, 0),
                RGBColor(166, 86, 40),
            ];
            MORE[k % MORE.len()]
        }
    }
}

/// Viridis at t in [0, 1] (linear between eight anchors of the matplotlib map).
pub fn viridis(t: f64) -> RGBColor {
    const A: [(u8, u8, u8); 8] = [
        (68, 1, 84),
        (70, 50, 126),
        (54, 92, 141),
        (39, 127, 142),
        (31, 161, 135),
        (74, 193, 109),
        (160, 218, 57),
        (253, 231, 37),
    ];
    let t = t.clamp(0.0, 1.0) * (A.len() - 1) as f64;
    let (i, f) = ((t.floor() as usize).min(A.len() - 2), t - t.floor().min((A.len() - 2) as f64));
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    RGBColor(mix(A[i].0, A[i + 1].0), mix(A[i].1, A[i + 1].1), mix(A[i].2, A[i + 1].2))
}

/// The unit of a CSV column, for labels.
pub fn unit(column: &str) -> &'static str {
    if let Some(p) = Param::from_key(column) {
        return match p.unit() {
            "1" => "",
            u => u,
        };
    }
    let base = column.trim_end_matches("_std");
    if let Some(q) = crate::observables::quantity(base) {
        return q.unit;
    }
    // phase_drift, phase_jitter and their uncoupled values (rad), and their ratios.
    match base.starts_with("phase") && !base.ends_with("ratio") {
        true => "rad",
        false => "",
    }
}

fn label(column: &str) -> String {
    match unit(column) {
        "" => column.to_string(),
        u => format!("{column} ({u})"),
    }
}

/// Edges of the cells around sorted values: midpoints, the ends half a gap outside.
fn edges(v: &[f64]) -> Vec<f64> {
    if v.len() == 1 {
        let d = if v[0] == 0.0 { 0.5 } else { v[0].abs() * 0.05 };
        return vec![v[0] - d, v[0] + d];
    }
    let mut e = vec![v[0] - (v[1] - v[0]) / 2.0];
    e.extend(v.windows(2).map(|w| (w[0] + w[1]) / 2.0));
    e.push(v[v.len() - 1] + (v[v.len() - 1] - v[v.len() - 2]) / 2.0);
    e
}

/// Whether plotters can draw the range [a, b]: finite, not astronomically large, and wide
/// enough, relative to its values, for its tick marks.
fn drawable(a: f64, b: f64) -> bool {
    let m = a.abs().max(b.abs());
    a.is_finite() && b.is_finite() && m < 1e300 && b - a > 1e-300 && b - a > 1e-9 * m
}

fn unique_sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(|a, b| a.total_cmp(b));
    v.dedup();
    v
}

fn err(path: &Path, msg: impl std::fmt::Display) -> Error {
    Error::Usage(format!("plot {}: {msg}", path.display()))
}

fn axis_value(path: &Path, column: &str, cell: &str) -> Result<f64, Error> {
    if column == "coupling" {
        return match cell {
            "bidirectional" => Ok(0.0),
            "unidirectional" => Ok(1.0),
            _ => Err(err(path, format!("`{cell}` in column coupling"))),
        };
    }
    let v: f64 = cell
        .parse()
        .map_err(|_| err(path, format!("`{cell}` in column {column} is not a number")))?;
    if !v.is_finite() {
        return Err(err(path, format!("`{cell}` in column {column} is not a finite axis value")));
    }
    // −0 and 0 are one cell.
    Ok(v + 0.0)
}

/// Draw with `render` into the temporary file of `png` (its name ends in `.png`, from which
/// plotters picks the encoder) and rename it into place: nothing half drawn is left behind.
pub fn write_picture(
    png: &Path,
    render: impl FnOnce(&Path) -> Result<(), Error>,
) -> Result<(), Error> {
    let mut staged = super::atomic::Staged::new();
    let tmp = staged.temp_for(png);
    render(&tmp)?;
    staged.commit()
}

/// Draw `spec` from the long CSV `csv` into `png`.
pub fn render(csv: &Path, spec: &PlotSpec, png: &Path) -> Result<Layout, Error> {
    let mut rdr = ::csv::Reader::from_path(csv).map_err(|e| err(csv, e))?;
    let header: Vec<String> =
        rdr.headers().map_err(|e| err(csv, e))?.iter().map(String::from).collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| err(csv, format!("no column `{name}`; columns: {}", header.join(", "))))
    };
    let (cx, cy, cz) = (col(&spec.x)?, col(&spec.y)?, col(&spec.z)?);
    let mut cells: Vec<(f64, f64, String)> = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| err(csv, e))?;
        cells.push((
            axis_value(csv, &spec.x, &rec[cx])?,
            axis_value(csv, &spec.y, &rec[cy])?,
            rec[cz].to_string(),
        ));
    }
    if cells.is_empty() {
        return Err(err(csv, "no rows"));
    }
    let xs = unique_sorted(cells.iter().map(|c| c.0).collect());
    let ys = unique_sorted(cells.iter().map(|c| c.1).collect());
    if cells.len() != xs.len() * ys.len() {
        return Err(err(
            csv,
            format!(
                "{} rows for {} × {} cells of ({}, {}): plot a grid whose other axes hold one value each",
                cells.len(),
                xs.len(),
                ys.len(),
                spec.x,
                spec.y
            ),
        ));
    }
    let numeric = cells.iter().all(|c| c.2.is_empty() || c.2.parse::<f64>().is_ok());
    let value = |s: &str| -> Option<f64> {
        let v: f64 = s.parse().ok()?;
        let v = if spec.log { (v > 0.0).then(|| v.log10())? } else { v };
        v.is_finite().then_some(v)
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut categories: BTreeMap<String, usize> = BTreeMap::new();
    if numeric {
        for c in &cells {
            if let Some(v) = value(&c.2) {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if !drawable(lo, hi) {
            // One value (or values too close to tell apart): a unit-wide bar around it.
            (lo, hi) = if lo.abs() < 1e300 { (lo - 0.5, lo + 0.5) } else { (0.0, 1.0) };
        }
    } else {
        if spec.log {
            return Err(err(
                csv,
                format!("log colouring needs a numeric column; `{}` is not", spec.z),
            ));
        }
        for c in &cells {
            let k = categories.len();
            categories.entry(c.2.clone()).or_insert(k);
        }
    }
    // Categories in the order of the classes where they are classes.
    let order = |name: &str| {
        crate::classify::Class::ALL.iter().position(|c| c.name() == name).unwrap_or(usize::MAX)
    };
    let mut legend: Vec<(String, RGBColor)> =
        categories.keys().cloned().map(|n| (n, BLACK)).collect();
    legend.sort_by_key(|(n, _)| (order(n), n.clone()));
    for (k, (n, c)) in legend.iter_mut().enumerate() {
        *c = category_color(n, k);
    }
    let color_of = |s: &str| -> RGBColor {
        if numeric {
            value(s).map_or(MISSING, |v| viridis((v - lo) / (hi - lo)))
        } else {
            legend.iter().find(|(n, _)| n == s).map_or(MISSING, |(_, c)| *c)
        }
    };

    register_font();
    let (ex, ey) = (edges(&xs), edges(&ys));
    if !ex.iter().chain(&ey).all(|v| v.is_finite())
        || ex[0] == ex[ex.len() - 1]
        || ey[0] == ey[ey.len() - 1]
    {
        return Err(err(csv, "the axis values span too wide or too narrow a range to draw"));
    }
    let draw = |e: Box<dyn std::error::Error>| {
        Error::Backend(format!("cannot draw {}: {e}", png.display()))
    };
    let root = BitMapBackend::new(png, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw(e.into()))?;
    let (map, side) = root.split_horizontally(WIDTH - 170);
    let zlabel = if spec.log { format!("log10 {}", label(&spec.z)) } else { label(&spec.z) };
    let caption = format!("{} over {} and {}", spec.z, spec.x, spec.y);
    let mut chart = ChartBuilder::on(&map)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(78)
        .build_cartesian_2d(ex[0]..ex[ex.len() - 1], ey[0]..ey[ey.len() - 1])
        .map_err(|e| draw(e.into()))?;
    let index =
        |v: &[f64], x: f64| v.binary_search_by(|p| p.total_cmp(&x)).expect("a value of the axis");
    let mut grid_colors = vec![vec![MISSING; xs.len()]; ys.len()];
    for c in &cells {
        grid_colors[index(&ys, c.1)][index(&xs, c.0)] = color_of(&c.2);
    }
    chart
        .draw_series((0..ys.len()).flat_map(|iy| {
            let (ex, ey, g) = (&ex, &ey, &grid_colors);
            (0..xs.len()).map(move |ix| {
                Rectangle::new([(ex[ix], ey[iy]), (ex[ix + 1], ey[iy + 1])], g[iy][ix].filled())
            })
        }))
        .map_err(|e| draw(e.into()))?;
    let fmt = |v: &f64| {
        let a = v.abs();
        if a != 0.0 && !(1e-3..1e4).contains(&a) {
            format!("{v:.2e}")
        } else {
            format!("{v:.4}").trim_end_matches('0').trim_end_matches('.').to_string()
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(label(&spec.x))
        .y_desc(label(&spec.y))
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(|e| draw(e.into()))?;
    if let Some(b) = &spec.boundary {
        let locus = read_locus(b, spec)?;
        chart
            .draw_series(LineSeries::new(locus.iter().copied(), WHITE.stroke_width(4)))
            .map_err(|e| draw(e.into()))?
            .label("λ_c (gyroscan boundary)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(locus.iter().copied(), RED.stroke_width(2)))
            .map_err(|e| draw(e.into()))?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|e| draw(e.into()))?;
    }
    let centers = (0..ys.len())
        .map(|iy| {
            (0..xs.len())
                .map(|ix| {
                    chart.backend_coord(&((ex[ix] + ex[ix + 1]) / 2.0, (ey[iy] + ey[iy + 1]) / 2.0))
                })
                .collect()
        })
        .collect();

    // The colour bar or the legend.
    let side = side.margin(40, 60, 8, 8);
    if numeric {
        let mut bar = ChartBuilder::on(&side)
            .y_label_area_size(60)
            .caption(zlabel, ("sans-serif", 14))
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(|e| draw(e.into()))?;
        let steps = 200;
        bar.draw_series((0..steps).map(|k| {
            let (a, b) = (
                lo + (hi - lo) * k as f64 / steps as f64,
                lo + (hi - lo) * (k + 1) as f64 / steps as f64,
            );
            Rectangle::new([(0.0, a), (1.0, b)], viridis((k as f64 + 0.5) / steps as f64).filled())
        }))
        .map_err(|e| draw(e.into()))?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_label_formatter(&fmt)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| draw(e.into()))?;
    } else {
        for (k, (name, c)) in legend.iter().enumerate() {
            let y = 10 + 26 * k as i32;
            side.draw(&Rectangle::new([(0, y), (18, y + 18)], c.filled()))
                .map_err(|e| draw(e.into()))?;
            side.draw(&Text::new(name.clone(), (26, y + 2), ("sans-serif", 15)))
                .map_err(|e| draw(e.into()))?;
        }
    }
    root.present().map_err(|e| draw(e.into()))?;
    Ok(Layout { xs, ys, centers, legend })
}

/// The (x, y) points of the λ_c locus in a boundary CSV, sorted along the other axis.
fn read_locus(path: &Path, spec: &PlotSpec) -> Result<Vec<(f64, f64)>, Error> {
    let bad = |m: String| Error::Usage(format!("plot: the boundary CSV {}: {m}", path.display()));
    let mut rdr = ::csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
    let header: Vec<String> =
        rdr.headers().map_err(|e| bad(e.to_string()))?.iter().map(String::from).collect();
    let find = |n: &str| header.iter().position(|h| h == n);
    let lc = find("lambda_c")
        .ok_or_else(|| bad("no column `lambda_c`: is it a `gyroscan boundary` CSV?".into()))?;
    let (other, lambda_is_x) = match (spec.x.as_str(), spec.y.as_str()) {
        ("lambda", y) => (y.to_string(), true),
        (x, "lambda") => (x.to_string(), false),
        _ => {
            return Err(bad("the locus is drawn on maps with `lambda` on one of their axes".into()))
        }
    };
    let oc = find(&other).ok_or_else(|| bad(format!("no column `{other}`")))?;
    let mut pts = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let (l, o): (f64, f64) = match (rec[lc].parse(), rec[oc].parse()) {
            (Ok(l), Ok(o)) => (l, o),
            _ => continue,
        };
        if l.is_finite() {
            pts.push(if lambda_is_x { (l, o) } else { (o, l) });
        }
    }
    if lambda_is_x {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    } else {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(pts)
}

/// Whether a CSV header is that of `gyroscan response`.
pub fn is_response(header: &[String]) -> bool {
    rc::second_axis(header).is_some()
}

/// A `gyroscan response` CSV as resonance curves of column `y` (`r_x`, `r_y`, `theta_x` or
/// `theta_y`) over `drive_frequency`: averaged branches solid where stable and dashed where
/// not, saddle-nodes as black dots, the up-sweep as red circles and the down-sweep as blue
/// crosses. Needs a CSV without a second axis.
pub fn render_response(csv: &Path, y: &str, png: &Path) -> Result<(), Error> {
    let mut rdr = ::csv::Reader::from_path(csv).map_err(|e| err(csv, e))?;
    let header: Vec<String> =
        rdr.headers().map_err(|e| err(csv, e))?.iter().map(String::from).collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| err(csv, format!("no column `{name}`; columns: {}", header.join(", "))))
    };
    if let Some(Some(axis)) = rc::second_axis(&header) {
        return Err(err(
            csv,
            format!("draws a response without a second axis, this one has `{axis}`; plot one value at a time"),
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
    // (source, branch, kind, w, y, stable)
    let mut rows: Vec<(String, String, String, f64, f64, bool)> = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| err(csv, e))?;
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
    let root = BitMapBackend::new(png, (WIDTH, HEIGHT)).into_drawing_area();
    let draw = |e: &dyn std::fmt::Display| err(png, e);
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .margin_right(45)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .caption(format!("{y} over drive_frequency"), ("sans-serif", 22))
        .build_cartesian_2d(x0..x1, (y0 - if y0 == 0.0 { 0.0 } else { pad })..(y1 + pad))
        .map_err(|e| draw(&e))?;
    chart
        .configure_mesh()
        .x_desc(label(rc::DRIVE_FREQUENCY))
        .y_desc(match y {
            rc::R_X | rc::R_Y => format!("{y} (m)"),
            _ => format!("{y} (rad)"),
        })
        .label_style(("sans-serif", 15))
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
    let line = BLACK.stroke_width(2);
    for (stable, points) in runs {
        if stable {
            chart.draw_series(LineSeries::new(points, line)).map_err(|e| draw(&e))?;
        } else {
            chart.draw_series(DashedLineSeries::new(points, 6, 5, line)).map_err(|e| draw(&e))?;
        }
    }
    let saddles = finite()
        .filter(|r| r.2 == rc::SADDLE_NODE)
        .map(|r| Circle::new((r.3, r.4), 4, BLACK.filled()));
    chart.draw_series(saddles).map_err(|e| draw(&e))?;
    let up = RGBColor(213, 94, 0);
    let down = RGBColor(0, 114, 178);
    chart
        .draw_series(
            finite()
                .filter(|r| r.0 == rc::SWEEP_UP)
                .map(|r| Circle::new((r.3, r.4), 5, up.stroke_width(2))),
        )
        .map_err(|e| draw(&e))?
        .label("sweep up")
        .legend(move |(x, y)| Circle::new((x, y), 5, up.stroke_width(2)));
    chart
        .draw_series(
            finite()
                .filter(|r| r.0 == rc::SWEEP_DOWN)
                .map(|r| Cross::new((r.3, r.4), 4, down.stroke_width(2))),
        )
        .map_err(|e| draw(&e))?
        .label("sweep down")
        .legend(move |(x, y)| Cross::new((x, y), 4, down.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| draw(&e))?;
    root.present().map_err(|e| draw(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_runs_from_purple_to_yellow() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(-3.0), viridis(0.0));
    }

    #[test]
    fn cell_edges_are_midpoints() {
        assert_eq!(edges(&[0.0, 1.0, 3.0]), vec![-0.5, 0.5, 2.0, 4.0]);
        assert_eq!(edges(&[2.0]), vec![1.9, 2.1]);
    }

    #[test]
    fn units_follow_the_columns() {
        assert_eq!(unit("lambda"), "N/m");
        assert_eq!(unit("amp_y_3"), "m");
        assert_eq!(unit("phase_drift_ratio"), "");
        assert_eq!(unit("sense_phase_std"), "rad");
        assert_eq!(unit("sync_error"), "");
        assert_eq!(unit("n"), "");
    }
}
