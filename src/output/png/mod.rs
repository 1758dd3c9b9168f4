//! PNG maps of a scan's long CSV (`gyroscan plot`, `scan --png`): one observable over two
//! axes as coloured cells, axes labelled with their units, a colour bar (or, for categories
//! such as `class`, a legend), and optionally the λ_c locus of `gyroscan boundary` on top.
//! Drawn with plotters on its bitmap backend; the font (DejaVu Sans) is bundled, so nothing of
//! the system's is needed.

mod axis;
mod map;
mod response;

use std::path::{Path, PathBuf};

use plotters::prelude::*;

pub use map::{render, render_table};
pub use response::{is_response, render_response};

use super::slice::Where;
use crate::error::Error;
use crate::grid::Param;

/// What to draw.
#[derive(Clone, Debug, Default)]
pub struct PlotSpec {
    pub x: String,
    pub y: String,
    pub z: String,
    /// Colour by log10(z) (numeric z only).
    pub log: bool,
    /// A `gyroscan boundary` CSV whose λ_c locus is drawn over the map.
    pub boundary: Option<PathBuf>,
    /// The slice to draw: each other parameter column that varies is held at one value.
    pub wheres: Vec<Where>,
    /// The title instead of the one made from the columns.
    pub title: Option<String>,
    /// The picture's size in pixels instead of the default (960 × 640 for one panel).
    pub size: Option<(u32, u32)>,
}

/// `W×H` or `WxH` in pixels, each from 200 to 10000.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{s}`: write the size as W×H in pixels, e.g. 1600x1000");
    let (w, h) = s.split_once(['x', '×', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) =
        (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
    if !(200..=10_000).contains(&w) || !(200..=10_000).contains(&h) {
        return Err(format!("`{s}`: each side from 200 to 10000 pixels"));
    }
    Ok((w, h))
}

/// Where the cells landed, for checking a picture against its CSV.
#[derive(Clone, Debug)]
pub struct Layout {
    /// One panel, or one per value of the parameter of small multiples, in its order.
    pub panels: Vec<PanelLayout>,
    /// Colour of each category, for categorical maps.
    pub legend: Vec<(String, RGBColor)>,
    /// What the picture chose or could not check: each `--where KEY=VALUE` that took the nearest
    /// value, a locus matched on its columns only.
    pub notes: Vec<String>,
}

/// Where the cells of one panel landed.
#[derive(Clone, Debug)]
pub struct PanelLayout {
    /// `KEY = VALUE` of small multiples.
    pub title: Option<String>,
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// Pixel centre of cell (ix, iy), `centers[iy][ix]`.
    pub centers: Vec<Vec<(i32, i32)>>,
}

const WIDTH: u32 = 960;
const HEIGHT: u32 = 640;
const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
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

/// How a column is named in a picture: the paper's symbol for a parameter (λ, Ω_z, w_d),
/// the column's name otherwise.
fn symbol(column: &str) -> &str {
    match column {
        "lambda" => "λ",
        "Omega_z" => "Ω_z",
        "drive_frequency" => "w_d",
        "mass" => "m",
        "damping" => "c",
        "stiffness" => "κ",
        "cubic" => "μ",
        "noise_D" => "D",
        "tau_c" => "τ_c",
        other => other,
    }
}

/// " rad/s": the unit of a column after its value, if it has one.
fn unit_suffix(column: &str) -> String {
    match unit(column) {
        "" => String::new(),
        u => format!(" {u}"),
    }
}

/// An axis or colour-bar label: the symbol and the unit.
fn label(column: &str) -> String {
    match unit(column) {
        "" => symbol(column).to_string(),
        u => format!("{} ({u})", symbol(column)),
    }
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
    fn units_follow_the_columns() {
        assert_eq!(unit("lambda"), "N/m");
        assert_eq!(unit("amp_y_3"), "m");
        assert_eq!(unit("phase_drift_ratio"), "");
        assert_eq!(unit("sense_phase_std"), "rad");
        assert_eq!(unit("sync_error"), "");
        assert_eq!(unit("n"), "");
    }
}
