//! The output layer: writers of results, and the scan that produces them chunk by chunk.
//! Every format renders the same table of cells (see [`Table`]) and sits behind [`Output`];
//! [`write_all`] writes all outputs of a command atomically ([`crate::atomic`]). [`scan`] runs
//! a grid in chunks into a partial file (resume, shards); [`merge`] joins shards.

pub mod csv;
pub mod manifest;
pub mod merge;
pub mod parquet;
pub mod picture;
pub mod response_csv;
pub mod scan;
pub mod slice;
pub mod unsettled;

use std::io::Write;
use std::path::Path;

use crate::error::Error;
use crate::grid::{Grid, Param};
use crate::physics::classify::{classify, pattern, Class};
use crate::physics::observables::{Field, Observables, Status, NUMERIC};
use crate::physics::plan::Transient;

/// A scan's results as text cells: one row per grid point, in grid order.
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// Column names of a grid's long CSV.
pub fn columns(grid: &Grid) -> Vec<String> {
    let n = grid.max_n();
    let plan = &grid.plan;
    let mut h: Vec<String> = grid.axes.iter().map(|a| a.param.key().to_string()).collect();
    let numeric = Observables::numeric_names(n);
    h.extend(numeric.iter().cloned());
    h.extend(
        [
            "floquet_max_abs",
            "floquet_kind",
            "status",
            "diverged_period",
            "transient_periods_used",
            "settled",
        ]
        .map(String::from),
    );
    if plan.transient == Transient::Shoot {
        h.extend(["settled_by", "newton_iterations", "shoot_residual"].map(String::from));
    }
    h.extend(["class", "pattern", "phase_drift", "phase_jitter"].map(String::from));
    if plan.compare_uncoupled {
        h.extend(
            [
                "phase_drift_uncoupled",
                "phase_drift_ratio",
                "phase_jitter_uncoupled",
                "phase_jitter_ratio",
            ]
            .map(String::from),
        );
    }
    if plan.initial_conditions > 1 || plan.realizations > 1 {
        h.extend(Class::ALL.iter().map(|c| format!("fraction_{}", c.name())));
    }
    if plan.realizations > 1 {
        h.push("realizations_ok".to_string());
        h.extend(numeric.iter().map(|c| format!("{c}_std")));
    }
    h
}

/// Shortest text that reads back as the same f64: plain between 1e-4 and 1e15, scientific
/// otherwise (`8.4e-15`, not `0.0000000000000084`); `NaN` for a diverged point.
pub fn cell(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `v`, one of `values` (the values an axis takes), as a person reads it in a message or a
/// label: the shortest decimal within a tenth of the gap to its nearest other value, so
/// that neighbours stay apart (−0.8867 for −0.8866666666666667 among 64 values from −0.9 to
/// −0.86), written as [`cell`] writes it; the topology's name for `coupling`. The CSV keeps
/// every digit ([`axis_cell`]).
pub fn shown(param: Param, v: f64, values: &[f64]) -> String {
    if param == Param::Coupling {
        return axis_cell(param, v);
    }
    cell(rounded(v, values))
}

/// [`shown`]'s number: `v` itself where its shortest decimal has at most 6 significant digits
/// (a value the user wrote, or a round lattice value), else to the fewest significant digits
/// within a tenth of the gap to its nearest other value in `values` (`v` itself where it
/// has none, or is not finite).
pub fn rounded(v: f64, values: &[f64]) -> f64 {
    let digits = crate::grid::significant_digits(v);
    let gap =
        values.iter().map(|w| (w - v).abs()).filter(|&d| d > 0.0).fold(f64::INFINITY, f64::min);
    if digits <= 6 || !v.is_finite() || !gap.is_finite() {
        return v;
    }
    (1..17)
        .filter_map(|p| format!("{:.*e}", p - 1, v).parse::<f64>().ok())
        .find(|r| (r - v).abs() <= gap / 10.0)
        .unwrap_or(v)
}

/// An axis value as the CSV writes it: the topology's name for `coupling`, else [`cell`].
pub fn axis_cell(param: Param, v: f64) -> String {
    match param {
        Param::Coupling => Param::coupling_of(v).name().to_string(),
        _ => cell(v),
    }
}

impl Table {
    /// The rows of `results` (points 0.. of `grid`). With several realizations the numeric
    /// columns hold their mean, the `_std` columns their standard deviation, and `status`,
    /// `class`, `pattern` and the Floquet columns are those of realization 0.
    pub fn new(grid: &Grid, results: &[Observables]) -> Table {
        Table::for_points(grid, 0, results)
    }

    /// The rows of `results`, the observables of points `start..` of `grid`.
    pub fn for_points(grid: &Grid, start: usize, results: &[Observables]) -> Table {
        let rows = results.iter().enumerate().map(|(i, o)| row(grid, start + i, o)).collect();
        Table { header: columns(grid), rows }
    }
}

/// The cells of point `i` of `grid` with observables `o`, in the order of [`columns`].
pub fn row(grid: &Grid, i: usize, o: &Observables) -> Vec<String> {
    row_at(grid, &grid.point(i).coords, o)
}

/// [`row`] of the parameter point at `coords` (its axis values, in axis order).
pub fn row_at(grid: &Grid, coords: &[f64], o: &Observables) -> Vec<String> {
    let max_n = grid.max_n();
    let mut r: Vec<String> =
        grid.axes.iter().zip(coords).map(|(a, &v)| axis_cell(a.param, v)).collect();
    let numeric: Vec<f64> = match &o.ensemble {
        Some(e) => e.mean.clone(),
        None => o.numeric().into_iter().map(|(x, _)| x).collect(),
    };
    r.extend(padded(&numeric, o.mean_x.len(), max_n));
    // The multipliers of a non-periodic final state describe no orbit: none for `unlocked`.
    let class = classify(o);
    let floquet = o.floquet.filter(|_| class != Class::Unlocked);
    r.push(cell(floquet.map_or(f64::NAN, |f| f.max_abs)));
    r.push(floquet.map_or(String::new(), |f| f.kind.name().to_string()));
    r.push(o.status.name().to_string());
    r.push(o.diverged_period.map_or(String::new(), |p| p.to_string()));
    r.push(match o.status {
        Status::Ok => o.transient_periods.to_string(),
        _ => String::new(),
    });
    r.push(o.settled.to_string());
    if grid.plan.transient == Transient::Shoot {
        match &o.shooting {
            Some(s) => {
                r.extend([s.by.name().to_string(), s.newton_iterations.to_string()]);
                r.push(cell(s.residual));
            }
            None => r.extend(std::iter::repeat_n(String::new(), 3)),
        }
    }
    r.push(class.name().to_string());
    r.push(if o.status == Status::Ok { pattern(o) } else { String::new() });
    r.extend([cell(o.phase_drift), cell(o.phase_jitter)]);
    if let (Some(u), Some(v)) = (o.phase_drift_uncoupled, o.phase_jitter_uncoupled) {
        r.extend([cell(u), cell(o.phase_drift / u), cell(v), cell(o.phase_jitter / v)]);
    }
    let total: u32 = o.class_counts.iter().sum();
    r.extend(o.class_counts.iter().map(|&c| cell(c as f64 / total as f64)));
    if let Some(e) = &o.ensemble {
        r.push(e.ok.to_string());
        r.extend(padded(&e.std, o.mean_x.len(), max_n));
    }
    r
}

/// Cells of [`Observables::numeric`] values of a ring of `n` in the columns of rings up to
/// `max_n`: the per-gyroscope blocks of [`NUMERIC`] padded with empty cells for j > n.
fn padded(values: &[f64], n: usize, max_n: usize) -> Vec<String> {
    let mut out = Vec::with_capacity(values.len() + NUMERIC.len() * (max_n - n));
    let mut at = 0;
    for q in &NUMERIC {
        match q.field {
            Field::PerGyroscope(_) => {
                out.extend(values[at..at + n].iter().map(|&x| cell(x)));
                out.extend(std::iter::repeat_n(String::new(), max_n - n));
                at += n;
            }
            Field::Ring(_) => {
                out.push(cell(values[at]));
                at += 1;
            }
        }
    }
    out
}

/// The file format of a long table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Csv,
    /// Typed columns, zstd ([`parquet`]).
    Parquet,
}

impl Format {
    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Parquet => "parquet",
        }
    }

    /// The format a path's extension names (`.csv`, `.parquet`, `.pq`), if any.
    pub fn of_path(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "csv" => Some(Format::Csv),
            "parquet" | "pq" => Some(Format::Parquet),
            _ => None,
        }
    }

    /// The long table at `path` in this format; a Parquet file carries `metadata`.
    pub fn long_table(self, path: &Path, metadata: parquet::Metadata) -> Box<dyn Output> {
        match self {
            Format::Csv => Box::new(csv::LongCsv { path: path.to_path_buf() }),
            Format::Parquet => {
                Box::new(parquet::ParquetFile { path: path.to_path_buf(), metadata })
            }
        }
    }
}

/// One output file of a scan.
pub trait Output {
    /// Where it goes.
    fn path(&self) -> &Path;
    /// Render `table` of `grid` into `w`.
    fn write(&self, grid: &Grid, table: &Table, w: &mut dyn Write) -> std::io::Result<()>;
}

/// Check before any work that every one of `paths` can be written (creating nothing).
pub fn check_paths(paths: &[&Path]) -> Result<(), Error> {
    paths.iter().try_for_each(|p| crate::atomic::check_writable(p))
}

/// Write every output of `table` atomically, as one [`crate::atomic::Staged`] set: all or none.
pub fn write_all(outputs: &[Box<dyn Output>], grid: &Grid, table: &Table) -> Result<(), Error> {
    let mut staged = crate::atomic::Staged::new();
    for o in outputs {
        staged.write(o.path(), |w| o.write(grid, table, w))?;
    }
    staged.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Messages show the digits that tell an axis's values apart, no more.
    #[test]
    fn a_value_is_shown_to_the_digits_its_neighbours_need() {
        use crate::grid::{Axis, Scale};
        let axis = |from, to, steps, scale| Axis { param: Param::Lambda, from, to, steps, scale };
        let lambda = axis(-0.9, -0.86, 64, Scale::Linear).values();
        let v = lambda[21];
        assert_eq!(format!("{v}"), "-0.8866666666666667");
        assert_eq!(shown(Param::Lambda, v, &lambda), "-0.8867");
        // Every value stays apart from its neighbours.
        let all: Vec<f64> = lambda.iter().map(|&v| rounded(v, &lambda)).collect();
        assert!(all.windows(2).all(|w| w[1] > w[0]), "{all:?}");
        // Log axes and small values keep the CSV's notation; a single value is shown whole.
        let a_d = axis(1e-4, 2e-3, 32, Scale::Log).values();
        assert_eq!(shown(Param::AD, a_d[5], &a_d), cell(1.62e-4));
        assert_eq!(shown(Param::OmegaZ, 308.123456789, &[308.123456789]), "308.123456789");
        assert_eq!(shown(Param::Lambda, -0.5, &[-0.9, -0.5]), "-0.5");
        // What the user wrote stays as written, whatever the gaps.
        assert_eq!(shown(Param::OmegaZ, 308.0, &[0.0, 308.0, 1000.0]), "308");
    }
}
