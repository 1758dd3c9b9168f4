//! Parquet: the same table of cells as the CSV, typed. Floats are f64 (a cell is the shortest
//! text that reads back as its f64, so the bits are the CSV's), counts and indices i64, flags
//! booleans, names strings with dictionary encoding; an empty cell is a null, `NaN` a NaN.
//! zstd-compressed, in row groups of [`ROW_GROUP_ROWS`] rows counted from the first row (so
//! neither chunking nor sharding changes a byte), with what the rows were computed from in the
//! file's key-value metadata ([`Metadata`]). Written with the `parquet` crate's low-level
//! writer (no Arrow), read back by its record reader for `merge` and `plot`.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use parquet::basic::{Compression, LogicalType, Repetition, Type as Physical, ZstdLevel};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::types::{ColumnPath, Type};

use super::{cell, Output, Table};
use crate::grid::Grid;

/// Rows per row group: a reader can skip to any 65,536 rows; the largest automatic chunk.
pub const ROW_GROUP_ROWS: usize = 1 << 16;

/// The four magic bytes a Parquet file starts (and ends) with.
const MAGIC: &[u8; 4] = b"PAR1";

/// zstd level of every column chunk.
const ZSTD_LEVEL: i32 = 3;

/// How a column is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Float,
    Int,
    Bool,
    /// A name from a small set (dictionary-encoded).
    Text,
}

/// Names (dictionary-encoded strings) among the columns gyroscan writes.
const TEXT: [&str; 11] = [
    "coupling",
    "settled_by",
    "floquet_kind",
    "status",
    "class",
    "pattern",
    "start",
    "point_type",
    "multiplier_kind",
    "kind",
    "source",
];

/// Counts, indices and ring sizes.
const INT: [&str; 10] = [
    "n",
    "newton_iterations",
    "diverged_period",
    "transient_periods_used",
    "realizations_ok",
    "level",
    "branch",
    "parent_branch",
    "curve",
    "unstable_directions",
];

const BOOL: [&str; 2] = ["settled", "stable"];

/// The storage of the column named `column` of any gyroscan table: the names above, `i_KEY`
/// (a refined map's lattice index) an integer, every other column a float.
pub fn kind_of(column: &str) -> Kind {
    if TEXT.contains(&column) {
        Kind::Text
    } else if INT.contains(&column) || column.starts_with("i_") {
        Kind::Int
    } else if BOOL.contains(&column) {
        Kind::Bool
    } else {
        Kind::Float
    }
}

/// Whether the file at `path` is a Parquet file (by its first bytes, whatever its name).
pub fn is_parquet(path: &Path) -> bool {
    let mut head = [0u8; 4];
    File::open(path).and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head)).is_ok()
        && &head == MAGIC
}

/// The key-value metadata of a file: `gyroscan.grid_toml` (the resolved grid, every default
/// written out) and `gyroscan.record` (JSON: what computed the rows; for a scan its manifest
/// without the timings and memory, which would make the bytes differ from run to run).
pub type Metadata = Vec<(String, String)>;

/// The schema of `header`: one optional column per name, typed by [`kind_of`].
fn schema(header: &[String]) -> parquet::errors::Result<Type> {
    let fields = header
        .iter()
        .map(|name| {
            let (physical, logical) = match kind_of(name) {
                Kind::Float => (Physical::DOUBLE, None),
                Kind::Int => (Physical::INT64, None),
                Kind::Bool => (Physical::BOOLEAN, None),
                Kind::Text => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
            };
            Type::primitive_type_builder(name, physical)
                .with_repetition(Repetition::OPTIONAL)
                .with_logical_type(logical)
                .build()
                .map(Arc::new)
        })
        .collect::<parquet::errors::Result<Vec<_>>>()?;
    Type::group_type_builder("gyroscan").with_fields(fields).build()
}

/// What the writer writes into: bytes taken out after every row group, so that at most one row
/// group is held in memory whatever the file's size.
#[derive(Clone, Default)]
struct Spool(Arc<Mutex<Vec<u8>>>);

impl Write for Spool {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("not poisoned").extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Spool {
    fn drain_into(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let bytes = std::mem::take(&mut *self.0.lock().expect("not poisoned"));
        w.write_all(&bytes)
    }
}

fn invalid(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string())
}

/// Write the table of `header` and `rows` (cells, as the CSV has them) as Parquet into `w`.
/// A cell that does not read as its column's kind is an error naming the column and the row.
pub fn write_rows<E: std::fmt::Display>(
    header: &[String],
    rows: impl Iterator<Item = Result<Vec<String>, E>>,
    metadata: &Metadata,
    w: &mut dyn Write,
) -> std::io::Result<()> {
    let kinds: Vec<Kind> = header.iter().map(|h| kind_of(h)).collect();
    let mut props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(ZSTD_LEVEL).map_err(invalid)?))
        .set_dictionary_enabled(false)
        .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
        .set_created_by(format!("gyroscan {}", env!("CARGO_PKG_VERSION")))
        .set_key_value_metadata(Some(
            metadata.iter().map(|(k, v)| KeyValue::new(k.clone(), v.clone())).collect(),
        ));
    for (name, kind) in header.iter().zip(&kinds) {
        if *kind == Kind::Text {
            props = props.set_column_dictionary_enabled(ColumnPath::from(name.as_str()), true);
        }
    }
    let spool = Spool::default();
    let mut writer = SerializedFileWriter::new(
        spool.clone(),
        Arc::new(schema(header).map_err(invalid)?),
        Arc::new(props.build()),
    )
    .map_err(invalid)?;
    let mut group: Vec<Vec<String>> = Vec::with_capacity(ROW_GROUP_ROWS.min(4096));
    let mut first_row = 0;
    let mut rows = rows.peekable();
    while rows.peek().is_some() {
        group.clear();
        while group.len() < ROW_GROUP_ROWS {
            match rows.next() {
                Some(r) => group.push(r.map_err(invalid)?),
                None => break,
            }
        }
        write_group(&mut writer, header, &kinds, &group, first_row)?;
        first_row += group.len();
        spool.drain_into(w)?;
    }
    writer.close().map_err(invalid)?;
    spool.drain_into(w)
}

/// One row group: every column's values and definition levels (0: null).
fn write_group(
    writer: &mut SerializedFileWriter<Spool>,
    header: &[String],
    kinds: &[Kind],
    rows: &[Vec<String>],
    first_row: usize,
) -> std::io::Result<()> {
    let mut g = writer.next_row_group().map_err(invalid)?;
    let mut c = 0;
    while let Some(mut column) = g.next_column().map_err(invalid)? {
        let bad = |r: usize, what: &str| {
            invalid(format!(
                "row {}: column `{}` = `{}` is not {what}",
                first_row + r + 1,
                header[c],
                rows[r].get(c).map_or("", |s| s.as_str())
            ))
        };
        let cells = |r: usize| rows[r].get(c).map_or("", |s| s.as_str());
        let levels: Vec<i16> = (0..rows.len()).map(|r| i16::from(!cells(r).is_empty())).collect();
        let present = (0..rows.len()).filter(|&r| !cells(r).is_empty());
        match kinds[c] {
            Kind::Float => {
                let v = present
                    .map(|r| cells(r).parse::<f64>().map_err(|_| bad(r, "a number")))
                    .collect::<std::io::Result<Vec<f64>>>()?;
                column.typed::<DoubleType>().write_batch(&v, Some(&levels), None)
            }
            Kind::Int => {
                let v = present
                    .map(|r| {
                        let s = cells(r);
                        s.parse::<i64>().or_else(|_| match s.parse::<f64>() {
                            Ok(x) if x.fract() == 0.0 && x.abs() < 9e15 => Ok(x as i64),
                            _ => Err(bad(r, "an integer")),
                        })
                    })
                    .collect::<std::io::Result<Vec<i64>>>()?;
                column.typed::<Int64Type>().write_batch(&v, Some(&levels), None)
            }
            Kind::Bool => {
                let v = present
                    .map(|r| match cells(r) {
                        "true" => Ok(true),
                        "false" => Ok(false),
                        _ => Err(bad(r, "true or false")),
                    })
                    .collect::<std::io::Result<Vec<bool>>>()?;
                column.typed::<BoolType>().write_batch(&v, Some(&levels), None)
            }
            Kind::Text => {
                let v: Vec<ByteArray> = present.map(|r| ByteArray::from(cells(r))).collect();
                column.typed::<ByteArrayType>().write_batch(&v, Some(&levels), None)
            }
        }
        .map_err(invalid)?;
        column.close().map_err(invalid)?;
        c += 1;
    }
    g.close().map_err(invalid)?;
    Ok(())
}

/// A Parquet file's header, metadata and rows as the cells the CSV would have: floats by
/// [`cell`], integers and booleans as text, nulls empty. Rows are read one at a time.
pub struct Reader {
    pub header: Vec<String>,
    pub metadata: Metadata,
    rows: parquet::record::reader::RowIter<'static>,
}

impl Reader {
    pub fn open(path: &Path) -> Result<Reader, String> {
        let file = File::open(path).map_err(|e| e.to_string())?;
        let reader = SerializedFileReader::new(file).map_err(|e| format!("not Parquet ({e})"))?;
        let meta = reader.metadata().file_metadata();
        let header = meta.schema_descr().columns().iter().map(|c| c.name().to_string()).collect();
        let metadata = meta
            .key_value_metadata()
            .into_iter()
            .flatten()
            .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
            .collect();
        let rows = parquet::record::reader::RowIter::from_file_into(Box::new(reader));
        Ok(Reader { header, metadata, rows })
    }
}

impl Iterator for Reader {
    type Item = Result<Vec<String>, String>;

    fn next(&mut self) -> Option<Self::Item> {
        let row = self.rows.next()?;
        Some(row.map_err(|e| e.to_string()).map(|row| {
            row.get_column_iter()
                .map(|(_, f)| match f {
                    Field::Null => String::new(),
                    Field::Double(x) => cell(*x),
                    Field::Long(k) => k.to_string(),
                    Field::Bool(b) => b.to_string(),
                    Field::Str(s) => s.clone(),
                    other => other.to_string(),
                })
                .collect()
        }))
    }
}

/// The whole of a Parquet file as a [`Table`] (for `plot`, which holds its rows anyway).
pub fn read_table(path: &Path) -> Result<Table, String> {
    let r = Reader::open(path)?;
    let header = r.header.clone();
    let rows = r.collect::<Result<Vec<_>, _>>()?;
    Ok(Table { header, rows })
}

/// A command's table as a Parquet file, with `metadata`.
pub struct ParquetFile {
    pub path: PathBuf,
    pub metadata: Metadata,
}

impl Output for ParquetFile {
    fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self, _grid: &Grid, table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
        write_table(table, &self.metadata, w)
    }
}

/// `table` as Parquet with `metadata`.
pub fn write_table(table: &Table, metadata: &Metadata, w: &mut dyn Write) -> std::io::Result<()> {
    let rows = table.rows.iter().map(|r| Ok::<_, String>(r.clone()));
    write_rows(&table.header, rows, metadata, w)
}

/// The rows of the CSV at `csv` (header first), read one at a time, as Parquet into `w`.
pub fn write_csv_rows(csv: &Path, metadata: &Metadata, w: &mut dyn Write) -> std::io::Result<()> {
    let mut r = ::csv::Reader::from_path(csv).map_err(invalid)?;
    let header: Vec<String> = r.headers().map_err(invalid)?.iter().map(String::from).collect();
    let rows = r.into_records().map(|rec| rec.map(|rec| rec.iter().map(String::from).collect()));
    write_rows(&header, rows, metadata, w)
}
