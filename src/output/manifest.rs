//! The JSON manifest beside each CSV: what was computed, how, on which device, and how long it
//! took.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::{Output, Table};
use crate::grid::Grid;

pub struct Manifest {
    pub path: PathBuf,
    pub value: serde_json::Value,
}

impl Manifest {
    /// `scan.csv` → `scan.json`.
    pub fn path_for(long_path: &Path) -> PathBuf {
        long_path.with_extension("json")
    }
}

impl Output for Manifest {
    fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self, _grid: &Grid, _table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
        serde_json::to_writer_pretty(&mut *w, &self.value)?;
        writeln!(w)
    }
}
