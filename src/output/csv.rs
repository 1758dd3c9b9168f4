//! CSV writers: the long table (one row per point) and the matrix of one observable over a
//! two-axis grid (heatmap form).

use std::io::Write;
use std::path::{Path, PathBuf};

use super::{Output, Table};
use crate::error::Error;
use crate::grid::Grid;

/// One row per grid point, header first.
pub struct LongCsv {
    pub path: PathBuf,
}

impl Output for LongCsv {
    fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self, _grid: &Grid, table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
        write_table(table, w)
    }
}

/// Columns `names` of the CSV at `path`, as a table (only those cells are kept in memory).
pub fn read_columns(path: &Path, names: &[String]) -> Result<Table, String> {
    let mut rdr = ::csv::Reader::from_path(path).map_err(|e| e.to_string())?;
    let header = rdr.headers().map_err(|e| e.to_string())?.clone();
    let index = names
        .iter()
        .map(|n| {
            header.iter().position(|h| h == n).ok_or_else(|| {
                let all: Vec<&str> = header.iter().collect();
                format!("no column `{n}`; columns: {}", all.join(", "))
            })
        })
        .collect::<Result<Vec<usize>, String>>()?;
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| e.to_string())?;
        rows.push(index.iter().map(|&k| rec[k].to_string()).collect());
    }
    Ok(Table { header: names.to_vec(), rows })
}

/// `table` as CSV, header first.
pub fn write_table(table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
    let mut csv = ::csv::Writer::from_writer(w);
    csv.write_record(&table.header)?;
    for row in &table.rows {
        csv.write_record(row)?;
    }
    csv.flush()
}

/// Matrix of column `column` over the two axes with more than one value: first row the second
/// axis's values, first column the first axis's values, corner `first\second`.
pub struct HeatmapCsv {
    pub path: PathBuf,
    pub column: String,
    /// Indices in `grid.axes` of the row axis and the column axis.
    axes: (usize, usize),
}

impl HeatmapCsv {
    /// Heatmap of `column` beside `long_path` (`scan.csv` → `scan.sync_error.csv`); checks that
    /// the grid has exactly two axes with more than one value and that the column exists.
    pub fn new(long_path: &Path, grid: &Grid, column: &str) -> Result<HeatmapCsv, Error> {
        let header = super::columns(grid);
        let swept: Vec<usize> = (0..grid.axes.len()).filter(|&k| grid.axes[k].steps > 1).collect();
        if swept.len() != 2 {
            return Err(Error::Usage(format!(
                "a heatmap needs a grid with exactly 2 axes of more than one value, this one has {}",
                swept.len()
            )));
        }
        let is_axis = grid.axes.iter().any(|a| a.param.key() == column);
        if is_axis || !header.iter().any(|h| h == column) {
            let choices: Vec<&str> = header[grid.axes.len()..].iter().map(String::as_str).collect();
            return Err(Error::Usage(format!(
                "`{column}` is not an observable column; choose one of {}",
                choices.join(", ")
            )));
        }
        let stem =
            long_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let path = long_path.with_file_name(format!("{stem}.{column}.csv"));
        Ok(HeatmapCsv { path, column: column.to_string(), axes: (swept[0], swept[1]) })
    }
}

impl Output for HeatmapCsv {
    fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self, grid: &Grid, table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
        let (ra, ca) = (&grid.axes[self.axes.0], &grid.axes[self.axes.1]);
        let col = table.header.iter().position(|h| *h == self.column).expect("checked in new");
        let mut csv = ::csv::Writer::from_writer(w);
        let mut first = vec![format!("{}\\{}", ra.param.key(), ca.param.key())];
        first.extend(ca.values().into_iter().map(|v| super::axis_cell(ca.param, v)));
        csv.write_record(&first)?;
        // Every other axis has one value, so point (i, j) is row i * ca.steps + j.
        for (i, v) in ra.values().into_iter().enumerate() {
            let mut rec = vec![super::axis_cell(ra.param, v)];
            rec.extend((0..ca.steps).map(|j| table.rows[i * ca.steps + j][col].clone()));
            csv.write_record(&rec)?;
        }
        csv.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observables::diverged;

    fn render(o: &dyn Output, grid: &Grid, table: &Table) -> String {
        let mut buf = Vec::new();
        o.write(grid, table, &mut buf).unwrap();
        String::from_utf8(buf).unwrap()
    }

    #[test]
    fn heatmap_is_the_long_table_pivoted() {
        let grid = Grid::from_toml(
            "[model]\nn = 2\n[axes]\nA_d = [1.0, 2.0]\nOmega_z = [5.0]\nlambda = [0.1, 0.2, 0.3]\n",
        )
        .unwrap();
        let mut results: Vec<_> = (0..6).map(|_| diverged(2, 7)).collect();
        for (i, r) in results.iter_mut().enumerate() {
            r.sync_error = i as f64;
        }
        let table = Table::new(&grid, &results);
        let long = render(&LongCsv { path: "x.csv".into() }, &grid, &table);
        let lines: Vec<&str> = long.lines().collect();
        assert_eq!(lines.len(), 7);
        assert!(lines[0].starts_with("A_d,Omega_z,lambda,mean_x_1,mean_x_2,amp_x_1"));
        assert!(lines[0]
            .ends_with("sync_error,sense_amplitude,sense_phase,settle,period_error,floquet_max_abs,floquet_kind,status,diverged_period,class,pattern,phase_drift,phase_jitter"));
        assert!(lines[6].starts_with("2,5,0.3,NaN"));
        assert!(lines[6].ends_with(",5,NaN,NaN,NaN,NaN,NaN,,diverged,7,diverged,,NaN,NaN"));

        let h = HeatmapCsv::new(Path::new("out/x.csv"), &grid, "sync_error").unwrap();
        assert_eq!(h.path, Path::new("out/x.sync_error.csv"));
        assert_eq!(render(&h, &grid, &table), "A_d\\lambda,0.1,0.2,0.3\n1,0,1,2\n2,3,4,5\n");
        assert!(HeatmapCsv::new(Path::new("x.csv"), &grid, "lambda").is_err());
        assert!(HeatmapCsv::new(Path::new("x.csv"), &grid, "sync").is_err());
    }
}
