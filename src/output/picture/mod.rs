//! Pictures of a scan's long CSV (`gyroscan plot`, `scan --png`): one observable over two
//! axes as coloured cells, axes labelled with their units, a colour bar (or, for categories
//! such as `class`, a legend), and optionally the λ_c locus of `gyroscan boundary` on top;
//! resonance curves of a response CSV; the waveforms of a trace. Drawn with plotters as PNG
//! (its bitmap backend), SVG (its SVG backend) or PDF ([`pdf`]), the format from the file's
//! extension; the font (DejaVu Sans) is bundled, so nothing of the system's is needed.

mod axis;
mod branches;
mod locus;
mod map;
pub mod pdf;
mod response;
mod trace;

use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

pub use branches::{is_branches, render_branches};
pub use map::{columns_of, render, render_table};
pub use response::{is_response, render_response};
pub use trace::{render_trace, Waveforms};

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
    /// The model parameters the CSV holds fixed without a column (those of its grid without an
    /// axis); `None`: read from the JSON beside the CSV where there is one.
    pub model: Option<Vec<(Param, f64)>>,
    /// A PNG's resolution: the picture of `size` drawn at `dpi / 96` times its pixels (fonts,
    /// lines and margins with it) and the PNG marked with this resolution.
    pub dpi: Option<u32>,
}

/// The file format of a picture, from its name's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Svg,
    Pdf,
}

impl Format {
    pub fn of(path: &Path) -> Result<Format, String> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("svg") => Ok(Format::Svg),
            Some("pdf") => Ok(Format::Pdf),
            _ => Err(format!(
                "{}: a picture is written as .png, .svg or .pdf; name the file with one of them",
                path.display()
            )),
        }
    }
}

/// `--dpi`: from 24 to 1200, and for a PNG only.
pub fn check_dpi(dpi: Option<u32>, path: &Path) -> Result<(), String> {
    match dpi {
        None => Ok(()),
        Some(d) if !(24..=1200).contains(&d) => {
            Err(format!("{d}: give a resolution from 24 to 1200 dpi"))
        }
        Some(_) if Format::of(path) != Ok(Format::Png) => Err(format!(
            "{}: an SVG or PDF is drawn in vectors and has no resolution; drop --dpi",
            path.display()
        )),
        Some(_) => Ok(()),
    }
}

/// Lengths of a picture in pixels at 96 dpi, times its scale (`dpi / 96` for a PNG, 1 for
/// vectors).
#[derive(Clone, Copy, Debug)]
pub struct Px(pub f64);

impl Px {
    /// The scale of a picture drawn to `path` with `spec`.
    fn of(spec: &PlotSpec) -> Px {
        Px(spec.dpi.map_or(1.0, |d| d as f64 / 96.0))
    }
    fn n(self, v: u32) -> u32 {
        (v as f64 * self.0).round().max(1.0) as u32
    }
    fn i(self, v: i32) -> i32 {
        (v as f64 * self.0).round() as i32
    }
    fn font(self, v: u32) -> (&'static str, f64) {
        ("sans-serif", v as f64 * self.0)
    }
    fn size(self, (w, h): (u32, u32)) -> (u32, u32) {
        (self.n(w), self.n(h))
    }
}

/// Run `$body` with `$root` the drawing area of a backend of `$path`'s format and `$size`
/// pixels (the PNG then marked with `$dpi`).
macro_rules! on_backend {
    ($path:expr, $size:expr, $dpi:expr, |$root:ident| $body:expr) => {{
        let (path, size): (&std::path::Path, (u32, u32)) = ($path, $size);
        let format =
            $crate::output::picture::Format::of(path).map_err($crate::error::Error::Usage)?;
        let result = match format {
            $crate::output::picture::Format::Png => {
                let $root = plotters::prelude::BitMapBackend::new(path, size).into_drawing_area();
                $body
            }
            $crate::output::picture::Format::Svg => {
                let $root = plotters::prelude::SVGBackend::new(path, size).into_drawing_area();
                $body
            }
            $crate::output::picture::Format::Pdf => {
                let $root =
                    $crate::output::picture::pdf::PdfBackend::new(path, size).into_drawing_area();
                $body
            }
        };
        if let (Ok(_), $crate::output::picture::Format::Png, Some(dpi)) = (&result, format, $dpi) {
            $crate::output::picture::mark_dpi(path, dpi)?;
        }
        result
    }};
}
pub(crate) use on_backend;

/// Mark the PNG at `path` with `dpi` pixels per inch: a pHYs chunk after its header.
pub fn mark_dpi(path: &Path, dpi: u32) -> Result<(), Error> {
    let io = |source| Error::Io { what: "cannot write", path: path.to_path_buf(), source };
    let png = std::fs::read(path).map_err(io)?;
    // Signature (8) and IHDR (4 length, 4 type, 13 data, 4 CRC).
    let at = 8 + 25;
    if png.len() < at || &png[12..16] != b"IHDR" {
        return Err(Error::Backend(format!("{}: not the PNG just drawn", path.display())));
    }
    let ppm = (dpi as f64 / 0.0254).round() as u32;
    let mut chunk = b"pHYs".to_vec();
    chunk.extend(ppm.to_be_bytes());
    chunk.extend(ppm.to_be_bytes());
    chunk.push(1); // unit: the metre
    let crc = crc32(&chunk);
    let mut out = Vec::with_capacity(png.len() + 21);
    out.extend(&png[..at]);
    out.extend(9u32.to_be_bytes());
    out.extend(&chunk);
    out.extend(crc.to_be_bytes());
    out.extend(&png[at..]);
    std::fs::write(path, out).map_err(io)
}

/// CRC-32 of PNG chunks (ISO 3309, reflected, polynomial 0xEDB88320).
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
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
pub(crate) const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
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
    if let Some(q) = crate::physics::observables::quantity(base) {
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

/// The legend of a chart of curves (branches, resonance curves) in its box, and the picture
/// finished; `fail` words a backend error.
fn legend_and_present<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    px: Px,
    fail: impl Fn(&dyn std::fmt::Display) -> Error,
) -> Result<(), Error>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(px.font(15))
        .draw()
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}

/// The header and the records of the CSV at `path`.
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<::csv::StringRecord>), Error> {
    let table = crate::output::csv::read_table(path).map_err(|e| err(path, e))?;
    Ok((table.header, table.rows.into_iter().map(::csv::StringRecord::from).collect()))
}

/// The index of column `name` in `header`, or an error listing the columns there are.
fn column(path: &Path, header: &[String], name: &str) -> Result<usize, Error> {
    header
        .iter()
        .position(|h| h == name)
        .ok_or_else(|| err(path, format!("no column `{name}`; columns: {}", header.join(", "))))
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

/// Draw with `render` into the temporary file of `picture` (its name ends in the same
/// extension, from which the format is picked) and rename it into place: nothing half drawn is
/// left behind.
pub fn write_picture(
    picture: &Path,
    render: impl FnOnce(&Path) -> Result<(), Error>,
) -> Result<(), Error> {
    let mut staged = crate::atomic::Staged::new();
    let tmp = staged.temp_for(picture);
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
    fn crc32_is_that_of_png() {
        // The CRC of an IEND chunk, as every PNG ends.
        assert_eq!(crc32(b"IEND"), 0xAE42_6082);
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
