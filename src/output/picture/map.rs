//! A scan's long CSV as a map: one observable over two axes as coloured cells, a colour bar
//! or a legend, the λ_c locus on top if asked. [`Map`] prepares the cells from a table;
//! [`draw`] draws them.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;

use super::axis::{linear_label, MapAxis};
use super::locus::{match_locus, read_locus};
use super::{
    axis_value, category_color, drawable, err, label, on_backend, register_font, symbol,
    unique_sorted, unit_suffix, viridis, Layout, PanelLayout, PlotSpec, Px, HEIGHT, MISSING, WIDTH,
};
use crate::error::Error;
use crate::grid::Param;
use crate::output::csv::read_columns;
use crate::output::manifest::fixed_beside;
use crate::output::slice::nearest;
use crate::output::{axis_cell, Table};

/// Draw `spec` from the long CSV `csv` into `out` (PNG, SVG or PDF): its x, y and z columns and its other
/// parameter columns read into a table, then [`render_table`].
pub fn render(csv: &Path, spec: &PlotSpec, png: &Path) -> Result<Layout, Error> {
    let names = columns_of(csv, spec)?;
    let table = read_columns(csv, &names).map_err(|e| err(csv, e))?;
    render_table(&table, csv, spec, png)
}

/// The columns of the table at `csv` that drawing `spec` reads: x, y, z and every parameter
/// column.
pub fn columns_of(csv: &Path, spec: &PlotSpec) -> Result<Vec<String>, Error> {
    let header = crate::output::csv::read_header(csv).map_err(|e| err(csv, e))?;
    let mut names = vec![spec.x.clone(), spec.y.clone(), spec.z.clone()];
    for h in header {
        if Param::from_key(&h).is_some() && !names.contains(&h) {
            names.push(h);
        }
    }
    Ok(names)
}

/// Draw `spec` from `table` (its columns `spec.x`, `spec.y` and `spec.z`, and the parameter
/// columns that `spec.wheres` choose from or that must hold one value; `source` names it in
/// messages) into `png`.
pub fn render_table(
    table: &Table,
    source: &Path,
    spec: &PlotSpec,
    png: &Path,
) -> Result<Layout, Error> {
    let map = Map::new(table, source, spec)?;
    draw(&map, source, spec, png)
}

/// The cells of a map (one panel, or one per value of a parameter: small multiples) and how
/// they are coloured, before any drawing.
struct Map {
    panels: Vec<Panel>,
    /// Whether z is numeric (a colour bar from `lo` to `hi`, shared by the panels) or
    /// categorical (`legend`).
    numeric: bool,
    lo: f64,
    hi: f64,
    legend: Vec<(String, RGBColor)>,
    /// Which value each of `spec.wheres` took where it was not one of the table's.
    notes: Vec<String>,
    /// The other parameter columns, each with its one value in these rows (for the title and
    /// to match a locus).
    fixed: Vec<(String, Param, f64)>,
    /// The model parameters fixed without a column (from the grid or the JSON beside the CSV),
    /// where known.
    model: Option<Vec<(Param, f64)>>,
}

/// A panel's title, held values and rows, before its cells are read.
type PanelRows<'t> = (Option<String>, Vec<(String, f64)>, Vec<&'t Vec<String>>);

/// The cells of one panel.
pub(super) struct Panel {
    /// `KEY = VALUE unit` of the parameter this panel holds, for small multiples.
    title: Option<String>,
    /// Every parameter column the panel holds at one value: the map's fixed ones and, for
    /// small multiples, the panel's own (to match a locus).
    pub(super) held: Vec<(String, f64)>,
    /// (x, y, z cell) of every row.
    cells: Vec<(f64, f64, String)>,
    /// The sorted distinct x and y values.
    xs: Vec<f64>,
    ys: Vec<f64>,
}

impl Map {
    fn new(table: &Table, csv: &Path, spec: &PlotSpec) -> Result<Map, Error> {
        let col = |name: &str| {
            table.header.iter().position(|h| h == name).ok_or_else(|| {
                err(csv, format!("no column `{name}`; columns: {}", table.header.join(", ")))
            })
        };
        let (cx, cy, cz) = (col(&spec.x)?, col(&spec.y)?, col(&spec.z)?);
        let (rows, notes, fixed, facet) = slice_rows(table, csv, spec)?;
        // One panel per value of the facet's column, or one of every row.
        let base: Vec<(String, f64)> = fixed.iter().map(|(k, _, v)| (k.clone(), *v)).collect();
        let groups: Vec<PanelRows> = match &facet {
            None => vec![(None, base.clone(), rows)],
            Some((k, param, values)) => values
                .iter()
                .map(|&v| {
                    let title = format!(
                        "{} = {}{}",
                        symbol(&table.header[*k]),
                        crate::output::shown(*param, v, values),
                        unit_suffix(&table.header[*k])
                    );
                    let rows = rows
                        .iter()
                        .filter(|r| axis_value(csv, &table.header[*k], &r[*k]).ok() == Some(v))
                        .copied()
                        .collect();
                    let mut held = base.clone();
                    held.push((table.header[*k].clone(), v));
                    (Some(title), held, rows)
                })
                .collect(),
        };
        let mut panels = Vec::with_capacity(groups.len());
        for (title, held, rows) in groups {
            let mut cells: Vec<(f64, f64, String)> = Vec::with_capacity(rows.len());
            for rec in rows {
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
            panels.push(Panel { title, held, cells, xs, ys });
        }
        let mut notes = notes;
        let model = match &spec.model {
            Some(m) => Some(m.clone()),
            None if spec.boundary.is_some() => fixed_beside(csv).map_err(|e| err(csv, e))?,
            // For the title only: a JSON beside the CSV that is not gyroscan's is ignored.
            None => fixed_beside(csv).ok().flatten(),
        };
        if let Some(b) = &spec.boundary {
            let facet = facet.as_ref().map(|(k, _, _)| table.header[*k].as_str());
            notes.extend(match_locus(csv, b, model.as_deref(), facet, &mut panels)?);
        }
        let cells: Vec<&(f64, f64, String)> = panels.iter().flat_map(|p| &p.cells).collect();
        let numeric = cells.iter().all(|c| c.2.is_empty() || c.2.parse::<f64>().is_ok());
        let value = |s: &str| value(s, spec.log);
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
            crate::physics::classify::Class::ALL
                .iter()
                .position(|c| c.name() == name)
                .unwrap_or(usize::MAX)
        };
        let mut legend: Vec<(String, RGBColor)> =
            categories.keys().cloned().map(|n| (n, BLACK)).collect();
        legend.sort_by_key(|(n, _)| (order(n), n.clone()));
        for (k, (n, c)) in legend.iter_mut().enumerate() {
            *c = category_color(n, k);
        }
        Ok(Map { panels, numeric, lo, hi, legend, notes, fixed, model })
    }

    /// The colour of a z cell.
    fn color_of(&self, s: &str, log: bool) -> RGBColor {
        if self.numeric {
            value(s, log).map_or(MISSING, |v| viridis((v - self.lo) / (self.hi - self.lo)))
        } else {
            self.legend.iter().find(|(n, _)| n == s).map_or(MISSING, |(_, c)| *c)
        }
    }
}

/// The rows of `table` in the slice `spec.wheres` choose (each KEY a parameter column, at
/// the value of the column nearest VALUE), with a note for each choice that was not exact,
/// every parameter column but x and y with its one value in them, and the one column that may
/// still vary (the facet of small multiples: column, parameter, its values); a second one that
/// varies is an error naming it.
#[expect(clippy::type_complexity, reason = "rows, notes, fixed values, facet: used once")]
fn slice_rows<'t>(
    table: &'t Table,
    csv: &Path,
    spec: &PlotSpec,
) -> Result<
    (
        Vec<&'t Vec<String>>,
        Vec<String>,
        Vec<(String, Param, f64)>,
        Option<(usize, Param, Vec<f64>)>,
    ),
    Error,
> {
    let params: Vec<(usize, Param)> = table
        .header
        .iter()
        .enumerate()
        .filter(|(_, h)| **h != spec.x && **h != spec.y && **h != spec.z)
        .filter_map(|(k, h)| Param::from_key(h).map(|p| (k, p)))
        .collect();
    let mut rows: Vec<&Vec<String>> = table.rows.iter().collect();
    let mut notes = Vec::new();
    let mut chosen = Vec::new();
    for w in &spec.wheres {
        let bad = |m: String| err(csv, format!("{w}: {m}"));
        let Some(&(k, param)) = params.iter().find(|(k, _)| table.header[*k] == w.key) else {
            let keys: Vec<&str> = params.iter().map(|&(k, _)| table.header[k].as_str()).collect();
            return Err(bad(format!(
                "`{}` is not a parameter column of this CSV besides x and y; those are: {}",
                w.key,
                keys.join(", ")
            )));
        };
        let values = column_values(&rows, k, csv, &w.key)?;
        let (i, exact) = nearest(&values, param, &w.value).map_err(bad)?;
        if !exact {
            notes.push(format!(
                "--where {w}: the nearest value in the CSV is {}",
                axis_cell(param, values[i])
            ));
        }
        let mut kept = Vec::with_capacity(rows.len());
        for r in rows {
            if axis_value(csv, &w.key, &r[k])? == values[i] {
                kept.push(r);
            }
        }
        rows = kept;
        chosen.push(k);
    }
    let mut fixed = Vec::new();
    let mut facet = None;
    for &(k, param) in &params {
        let values = column_values(&rows, k, csv, &table.header[k])?;
        if let [v] = values[..] {
            fixed.push((table.header[k].clone(), param, v));
        }
        if values.len() > 1 && !chosen.contains(&k) && facet.is_none() {
            facet = Some((k, param, values));
        } else if values.len() > 1 && !chosen.contains(&k) {
            return Err(Error::NeedsWhere {
                what: format!("plot {}", csv.display()),
                axis: table.header[k].clone(),
                values: values.iter().map(|&v| crate::output::shown(param, v, &values)).collect(),
            });
        }
    }
    Ok((rows, notes, fixed, facet))
}

/// The distinct values of column `k` of `rows`, sorted.
fn column_values(
    rows: &[&Vec<String>],
    k: usize,
    csv: &Path,
    name: &str,
) -> Result<Vec<f64>, Error> {
    let values = rows.iter().map(|r| axis_value(csv, name, &r[k])).collect::<Result<_, _>>()?;
    Ok(unique_sorted(values))
}

/// A numeric z cell as coloured: log10 of it on a log scale (none for v ≤ 0), none if not
/// finite.
fn value(s: &str, log: bool) -> Option<f64> {
    let v: f64 = s.parse().ok()?;
    let v = if log { (v > 0.0).then(|| v.log10())? } else { v };
    v.is_finite().then_some(v)
}

/// Draw `map` into `out` (PNG, SVG or PDF by its extension): each panel's cells and axes (the
/// locus on top if asked), then the colour bar or legend they share.
fn draw(map: &Map, csv: &Path, spec: &PlotSpec, out: &Path) -> Result<Layout, Error> {
    register_font();
    let k = map.panels.len();
    let cols = (k as f64).sqrt().ceil() as u32;
    let rows = (k as u32).div_ceil(cols);
    let size = spec.size.unwrap_or(if k == 1 {
        (WIDTH, HEIGHT)
    } else {
        (170 + cols * 480, 50 + rows * 400)
    });
    let px = Px::of(spec);
    on_backend!(out, px.size(size), spec.dpi, |root| draw_on(
        map,
        csv,
        spec,
        &root,
        (rows, cols),
        px
    ))
}

/// [`draw`] on the drawing area `root` of a backend, scaled by `px`, the panels in `grid`
/// (rows, columns).
fn draw_on<DB: DrawingBackend>(
    map: &Map,
    csv: &Path,
    spec: &PlotSpec,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    (rows, cols): (u32, u32),
    px: Px,
) -> Result<Layout, Error>
where
    DB::ErrorType: 'static,
{
    let k = map.panels.len();
    let draw = |e: Box<dyn std::error::Error>| Error::Backend(format!("cannot draw a map: {e}"));
    let width = root.dim_in_pixel().0;
    root.fill(&WHITE).map_err(|e| draw(e.into()))?;
    let (area, side) = root.split_horizontally(width - px.n(170));
    let mut caption =
        format!("{} over {} and {}", symbol(&spec.z), symbol(&spec.x), symbol(&spec.y));
    for (key, param, value) in &map.fixed {
        let value = axis_cell(*param, *value);
        caption.push_str(&format!(", {} = {value}{}", symbol(key), unit_suffix(key)));
    }
    // The grid's fixed parameters: those of the paper's maps always, the others where they
    // are not Table I's.
    let table_i = crate::physics::model::Physical::default();
    let always = |p: Param| matches!(p, Param::N | Param::AD | Param::Lambda | Param::OmegaZ);
    let mut model: Vec<(Param, f64)> = map.model.iter().flatten().copied().collect();
    model.sort_by_key(|&(p, _)| !always(p));
    for (p, v) in model {
        let always = always(p);
        let shown = [&spec.x, &spec.y].iter().any(|c| *c == p.key())
            || map.fixed.iter().any(|(k, _, _)| k == p.key());
        if (always || v != p.get(&table_i)) && !shown {
            let key = p.key();
            caption.push_str(&format!(
                ", {} = {}{}",
                symbol(key),
                axis_cell(p, v),
                unit_suffix(key)
            ));
        }
    }
    if let Some(t) = &spec.title {
        caption = t.clone();
    }
    let mut panels = Vec::with_capacity(k);
    if k == 1 {
        panels.push(draw_panel(&area, &map.panels[0], map, csv, spec, &caption, px)?);
    } else {
        let area = area.titled(&caption, px.font(20)).map_err(|e| draw(e.into()))?;
        for (panel, sub) in map.panels.iter().zip(area.split_evenly((rows as usize, cols as usize)))
        {
            let title = panel.title.clone().unwrap_or_default();
            panels.push(draw_panel(&sub, panel, map, csv, spec, &title, px)?);
        }
    }
    let zfmt = |v: &f64| linear_label(*v, map.lo, map.hi);
    draw_scale(&side.margin(px.n(40), px.n(60), px.n(8), px.n(8)), map, spec, &zfmt, px)
        .map_err(draw)?;
    root.present().map_err(|e| draw(e.into()))?;
    Ok(Layout { panels, legend: map.legend.clone(), notes: map.notes.clone() })
}

/// One panel of a map in `area`, titled `caption`: its cells, its axes and, if asked, the
/// λ_c locus; where its cells landed.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
    map: &Map,
    csv: &Path,
    spec: &PlotSpec,
    caption: &str,
    px: Px,
) -> Result<PanelLayout, Error>
where
    DB::ErrorType: 'static,
{
    let (xs, ys) = (&panel.xs, &panel.ys);
    let (ax, ay) = (MapAxis::new(&spec.x, xs.clone()), MapAxis::new(&spec.y, ys.clone()));
    let (ex, ey) = (ax.edges(), ay.edges());
    if !ex.iter().chain(&ey).all(|v| v.is_finite())
        || !drawable(ex[0], ex[ex.len() - 1])
        || !drawable(ey[0], ey[ey.len() - 1])
    {
        return Err(err(csv, "the axis values span too wide or too narrow a range to draw"));
    }
    let draw = |e: Box<dyn std::error::Error>| Error::Backend(format!("cannot draw a map: {e}"));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, px.font(20))
        .margin(px.n(12))
        .x_label_area_size(px.n(48))
        .y_label_area_size(px.n(78))
        .build_cartesian_2d(ex[0]..ex[ex.len() - 1], ey[0]..ey[ey.len() - 1])
        .map_err(|e| draw(e.into()))?;
    let index =
        |v: &[f64], x: f64| v.binary_search_by(|p| p.total_cmp(&x)).expect("a value of the axis");
    let mut grid_colors = vec![vec![MISSING; xs.len()]; ys.len()];
    for c in &panel.cells {
        grid_colors[index(ys, c.1)][index(xs, c.0)] = map.color_of(&c.2, spec.log);
    }
    chart
        .draw_series((0..ys.len()).flat_map(|iy| {
            let (ex, ey, g) = (&ex, &ey, &grid_colors);
            (0..xs.len()).map(move |ix| {
                Rectangle::new([(ex[ix], ey[iy]), (ex[ix + 1], ey[iy + 1])], g[iy][ix].filled())
            })
        }))
        .map_err(|e| draw(e.into()))?;
    let (x0, x1, y0, y1) = (ex[0], ex[ex.len() - 1], ey[0], ey[ey.len() - 1]);
    let (xfmt, yfmt) = (|t: &f64| ax.label(*t, x0, x1), |t: &f64| ay.label(*t, y0, y1));
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(label(&spec.x))
        .y_desc(label(&spec.y))
        .x_labels(ax.ticks())
        .y_labels(ay.ticks())
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style(px.font(14))
        .axis_desc_style(px.font(16))
        .draw()
        .map_err(|e| draw(e.into()))?;
    if let Some(b) = &spec.boundary {
        let locus: Vec<(f64, f64)> = read_locus(b, spec, &panel.held)?
            .into_iter()
            .map(|(x, y)| (ax.at(x), ay.at(y)))
            .collect();
        chart
            .draw_series(LineSeries::new(locus.iter().copied(), WHITE.stroke_width(px.n(4))))
            .map_err(|e| draw(e.into()))?
            .label("λ_c (gyroscan boundary)")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + px.i(18), y)], RED.stroke_width(px.n(2)))
            });
        chart
            .draw_series(LineSeries::new(locus.iter().copied(), RED.stroke_width(px.n(2))))
            .map_err(|e| draw(e.into()))?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(px.font(13))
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
    Ok(PanelLayout { title: panel.title.clone(), xs: xs.clone(), ys: ys.clone(), centers })
}

/// The colour bar of a numeric map, or the legend of a categorical one, in `side`.
fn draw_scale<DB: DrawingBackend>(
    side: &DrawingArea<DB, plotters::coord::Shift>,
    map: &Map,
    spec: &PlotSpec,
    fmt: &dyn Fn(&f64) -> String,
    px: Px,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let (lo, hi) = (map.lo, map.hi);
    let zlabel = if spec.log { format!("log10 {}", label(&spec.z)) } else { label(&spec.z) };
    if map.numeric {
        let mut bar = ChartBuilder::on(side)
            .y_label_area_size(px.n(60))
            .caption(zlabel, px.font(14))
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(|e| -> Box<dyn std::error::Error> { e.into() })?;
        let steps = 200;
        bar.draw_series((0..steps).map(|k| {
            let (a, b) = (
                lo + (hi - lo) * k as f64 / steps as f64,
                lo + (hi - lo) * (k + 1) as f64 / steps as f64,
            );
            Rectangle::new([(0.0, a), (1.0, b)], viridis((k as f64 + 0.5) / steps as f64).filled())
        }))
        .map_err(|e| -> Box<dyn std::error::Error> { e.into() })?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_label_formatter(&fmt)
            .label_style(px.font(13))
            .draw()
            .map_err(|e| -> Box<dyn std::error::Error> { e.into() })?;
    } else {
        for (k, (name, c)) in map.legend.iter().enumerate() {
            let y = px.i(10 + 26 * k as i32);
            side.draw(&Rectangle::new([(0, y), (px.i(18), y + px.i(18))], c.filled()))
                .map_err(|e| -> Box<dyn std::error::Error> { e.into() })?;
            side.draw(&Text::new(name.clone(), (px.i(26), y + px.i(2)), px.font(15)))
                .map_err(|e| -> Box<dyn std::error::Error> { e.into() })?;
        }
    }
    Ok(())
}
