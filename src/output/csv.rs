//! CSV writers: the long table (one row per point) and the matrix of one observable over a
//! two-axis grid (heatmap form); the readers of a long table, CSV or Parquet.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::slice::{facet_name, point_index, GridSlice};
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

/// Rows a thread formats at a time in [`write_rows`]: a few MB of text in memory at once
/// whatever the chunk's size.
const ROWS_PER_BATCH: usize = 512;

/// The CSV lines of `results`, the observables of points `start..` of `grid` (no header),
/// written to `w` in order, formatted on `threads` threads: what a csv writer of one row after
/// the other writes, the same bytes (each record's text depends only on its cells). Formatting
/// was a serial ~6 µs per row, 5 % of a 64 × 64 N = 3 scan of 200 periods on two cores.
pub fn write_rows(
    grid: &Grid,
    start: usize,
    results: &[crate::physics::observables::Observables],
    threads: usize,
    w: &mut dyn Write,
) -> std::io::Result<()> {
    let threads = threads.max(1);
    // The text of `part`, rows `first..` of the grid.
    let format = |first: usize, part: &[crate::physics::observables::Observables]| {
        let mut csv = ::csv::Writer::from_writer(Vec::new());
        for (k, o) in part.iter().enumerate() {
            csv.write_record(super::row(grid, first + k, o))?;
        }
        csv.into_inner().map_err(|e| e.into_error())
    };
    for (b, batch) in results.chunks(ROWS_PER_BATCH * threads).enumerate() {
        let first = start + b * ROWS_PER_BATCH * threads;
        let mut parts = batch.chunks(ROWS_PER_BATCH);
        let head = parts.next().unwrap_or_default();
        // The first part on this thread, the others on threads of their own (none with one).
        let (head, rest): (_, Vec<std::io::Result<Vec<u8>>>) = std::thread::scope(|scope| {
            let spawned: Vec<_> = parts
                .enumerate()
                .map(|(t, part)| {
                    scope.spawn(move || format(first + (t + 1) * ROWS_PER_BATCH, part))
                })
                .collect();
            let head = format(first, head);
            (
                head,
                spawned.into_iter().map(|h| h.join().expect("a row formatter panicked")).collect(),
            )
        });
        for text in std::iter::once(head).chain(rest) {
            w.write_all(&text?)?;
        }
    }
    Ok(())
}

/// The header of the table at `path`: a CSV, or a Parquet file (told by its first bytes).
pub fn read_header(path: &Path) -> Result<Vec<String>, String> {
    if super::parquet::is_parquet(path) {
        return Ok(super::parquet::Reader::open(path)?.header);
    }
    let mut rdr = ::csv::Reader::from_path(path).map_err(|e| e.to_string())?;
    Ok(rdr.headers().map_err(|e| e.to_string())?.iter().map(String::from).collect())
}

/// Columns `names` of the table at `path` (CSV or Parquet), as cells (only those are kept in
/// memory; a Parquet float as its CSV text).
pub fn read_columns(path: &Path, names: &[String]) -> Result<Table, String> {
    let header = read_header(path)?;
    let index = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .ok_or_else(|| format!("no column `{n}`; columns: {}", header.join(", ")))
        })
        .collect::<Result<Vec<usize>, String>>()?;
    let pick = |rec: &[String]| index.iter().map(|&k| rec[k].clone()).collect::<Vec<String>>();
    let mut rows = Vec::new();
    if super::parquet::is_parquet(path) {
        for rec in super::parquet::Reader::open(path)? {
            rows.push(pick(&rec?));
        }
    } else {
        let mut rdr = ::csv::Reader::from_path(path).map_err(|e| e.to_string())?;
        // One record read into again and again (not a new one per row).
        let mut rec = ::csv::StringRecord::new();
        while rdr.read_record(&mut rec).map_err(|e| e.to_string())? {
            rows.push(index.iter().map(|&k| rec[k].to_string()).collect());
        }
    }
    Ok(Table { header: names.to_vec(), rows })
}

/// Every column of the table at `path` (CSV or Parquet).
pub fn read_table(path: &Path) -> Result<Table, String> {
    let header = read_header(path)?;
    read_columns(path, &header)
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

/// Matrix of column `column` over two axes of a grid: first row the second axis's values,
/// first column the first axis's values, corner `first\second`; every other axis at one value
/// (its facet).
pub struct HeatmapCsv {
    pub path: PathBuf,
    pub column: String,
    /// Indices in `grid.axes` of the row axis and the column axis.
    axes: (usize, usize),
    /// (axis, value index) of the axes this matrix holds fixed.
    facet: Vec<(usize, usize)>,
}

impl HeatmapCsv {
    /// The heatmaps of `column` over `slice` of `grid`, beside `long_path`: the matrix of the
    /// first two axes the slice leaves free, one for each facet of the others
    /// (`scan.sync_error.csv`; `scan.sync_error.Omega_z=308.csv` where an axis of several values
    /// is held at one). Checks that the column exists and that two free axes are left.
    pub fn for_slice(
        long_path: &Path,
        grid: &Grid,
        column: &str,
        slice: &GridSlice,
    ) -> Result<Vec<HeatmapCsv>, Error> {
        let header = super::columns(grid);
        let [row, col, ..] = slice.free[..] else {
            let left: Vec<&str> = slice.free.iter().map(|&k| grid.axes[k].param.key()).collect();
            return Err(Error::Usage(format!(
                "a heatmap needs two axes of more than one value, this {} leaves {}{}",
                if slice.fixed.is_empty() { "grid" } else { "slice" },
                left.len(),
                if left.is_empty() { String::new() } else { format!(" ({})", left.join(", ")) }
            )));
        };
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
        Ok(slice
            .facets(grid)
            .into_iter()
            .map(|facet| {
                let name = match facet_name(grid, &facet) {
                    n if n.is_empty() => format!("{stem}.{column}.csv"),
                    n => format!("{stem}.{column}.{n}.csv"),
                };
                HeatmapCsv {
                    path: long_path.with_file_name(name),
                    column: column.to_string(),
                    axes: (row, col),
                    facet,
                }
            })
            .collect())
    }
}

impl Output for HeatmapCsv {
    fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self, grid: &Grid, table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
        let (ra, ca) = (&grid.axes[self.axes.0], &grid.axes[self.axes.1]);
        let col = table.header.iter().position(|h| *h == self.column).expect("checked");
        let mut index = vec![0; grid.axes.len()];
        for &(k, i) in &self.facet {
            index[k] = i;
        }
        let mut csv = ::csv::Writer::from_writer(w);
        let mut first = vec![format!("{}\\{}", ra.param.key(), ca.param.key())];
        first.extend(ca.values().into_iter().map(|v| super::axis_cell(ca.param, v)));
        csv.write_record(&first)?;
        for (i, v) in ra.values().into_iter().enumerate() {
            let mut rec = vec![super::axis_cell(ra.param, v)];
            index[self.axes.0] = i;
            for j in 0..ca.steps {
                index[self.axes.1] = j;
                rec.push(table.rows[point_index(grid, &index)][col].clone());
            }
            csv.write_record(&rec)?;
        }
        csv.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::observables::{diverged, Observables};

    fn render(o: &dyn Output, grid: &Grid, table: &Table) -> String {
        let mut buf = Vec::new();
        o.write(grid, table, &mut buf).unwrap();
        String::from_utf8(buf).unwrap()
    }

    /// Rows formatted in batches on several threads are the bytes one csv writer gives row
    /// after row, in order: batches full and partial, points starting mid-grid, 1 to 3 threads.
    #[test]
    fn rows_formatted_on_threads_are_the_serial_bytes() {
        let grid = Grid::from_toml(
            "[model]\nn = 3\n[axes]\nA_d = { from = 1e-4, to = 2e-3, steps = 40 }\n\
             lambda = { from = -0.9, to = -0.2, steps = 90 }\nOmega_z = [308.0]\n",
        )
        .unwrap();
        let start = 7;
        let results: Vec<_> = (start..grid.len())
            .map(|i| Observables { sync_error: i as f64 / 3.0, ..diverged(3, i as u64) })
            .collect();
        let mut serial = ::csv::Writer::from_writer(Vec::new());
        for (k, o) in results.iter().enumerate() {
            serial.write_record(crate::output::row(&grid, start + k, o)).unwrap();
        }
        let serial = serial.into_inner().unwrap();
        assert!(results.len() > 2 * ROWS_PER_BATCH * 3, "not a batch boundary on 3 threads");
        for threads in [1, 2, 3] {
            let mut out = Vec::new();
            write_rows(&grid, start, &results, threads, &mut out).unwrap();
            assert!(out == serial, "{threads} threads: other bytes than one writer's");
        }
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
            .ends_with("sync_error,sense_amplitude,sense_phase,settle,period_error,floquet_max_abs,floquet_kind,status,diverged_period,transient_periods_used,settled,class,pattern,phase_drift,phase_jitter"));
        assert!(lines[6].starts_with("2,5,0.3,NaN"));
        assert!(lines[6].ends_with(",5,NaN,NaN,NaN,NaN,NaN,,diverged,7,,false,diverged,,NaN,NaN"));

        let whole = GridSlice::new(&grid, &[]).unwrap();
        let heatmaps =
            |column: &str| HeatmapCsv::for_slice(Path::new("out/x.csv"), &grid, column, &whole);
        let h = heatmaps("sync_error").unwrap();
        assert_eq!(h.len(), 1);
        assert_eq!(h[0].path, Path::new("out/x.sync_error.csv"));
        assert_eq!(render(&h[0], &grid, &table), "A_d\\lambda,0.1,0.2,0.3\n1,0,1,2\n2,3,4,5\n");
        assert!(heatmaps("lambda").is_err());
        assert!(heatmaps("sync").is_err());
        // Fixing lambda leaves one swept axis: no matrix.
        let one = GridSlice::new(&grid, &["lambda=0.2".parse().unwrap()]).unwrap();
        let e = HeatmapCsv::for_slice(Path::new("x.csv"), &grid, "sync_error", &one).err().unwrap();
        assert!(e.to_string().contains("this slice leaves 1 (A_d)"), "{e}");
    }

    /// A third swept axis gives one matrix per value, each holding that value fixed.
    #[test]
    fn a_third_axis_gives_one_heatmap_per_value() {
        let grid = Grid::from_toml(
            "[model]\nn = 2\n[axes]\nA_d = [1.0, 2.0]\nlambda = [0.1, 0.2, 0.3]\nOmega_z = [0.0, 5.0]\n",
        )
        .unwrap();
        let mut results: Vec<_> = (0..12).map(|_| diverged(2, 7)).collect();
        for (i, r) in results.iter_mut().enumerate() {
            r.sync_error = i as f64;
        }
        let table = Table::new(&grid, &results);
        let whole = GridSlice::new(&grid, &[]).unwrap();
        let h = HeatmapCsv::for_slice(Path::new("x.csv"), &grid, "sync_error", &whole).unwrap();
        let names: Vec<_> = h.iter().map(|h| h.path.display().to_string()).collect();
        assert_eq!(names, ["x.sync_error.Omega_z=0.csv", "x.sync_error.Omega_z=5.csv"]);
        assert_eq!(render(&h[1], &grid, &table), "A_d\\lambda,0.1,0.2,0.3\n1,1,3,5\n2,7,9,11\n");
        // A where on the facet axis keeps its one matrix, named by it.
        let at5 = GridSlice::new(&grid, &["Omega_z=4".parse().unwrap()]).unwrap();
        let h = HeatmapCsv::for_slice(Path::new("x.csv"), &grid, "sync_error", &at5).unwrap();
        assert_eq!(h.len(), 1);
        assert_eq!(h[0].path, Path::new("x.sync_error.Omega_z=5.csv"));
    }
}
