//! `--format csv|parquet` and the output path it goes with.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::error::Error;
use crate::output::Format;

/// `--format`: the file format of the table a command writes.
#[derive(Args, Debug, Clone, Copy)]
pub struct FormatArgs {
    /// Table format: csv, or parquet (typed columns, zstd, the grid in its metadata)
    /// [default: by the extension of --out (.parquet or .pq), else csv].
    #[arg(long, value_enum, value_name = "FORMAT")]
    pub format: Option<FormatArg>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatArg {
    Csv,
    Parquet,
}

impl FormatArgs {
    /// The format, and the output path: `out`, or `default` called with the format's
    /// extension. A --format that --out's extension contradicts is refused.
    pub fn resolve(
        &self,
        out: Option<&Path>,
        default: impl FnOnce(&str) -> PathBuf,
    ) -> Result<(Format, PathBuf), Error> {
        let asked = self.format.map(|f| match f {
            FormatArg::Csv => Format::Csv,
            FormatArg::Parquet => Format::Parquet,
        });
        let named = out.and_then(Format::of_path);
        let format = match (asked, named) {
            (Some(a), Some(n)) if a != n => {
                return Err(Error::Usage(format!(
                    "--format {} but --out {} names {}: drop one, or make them agree",
                    a.extension(),
                    out.map(|p| p.display().to_string()).unwrap_or_default(),
                    n.extension()
                )))
            }
            (Some(a), _) => a,
            (None, Some(n)) => n,
            (None, None) => Format::Csv,
        };
        let path = match out {
            Some(p) => p.to_path_buf(),
            None => default(format.extension()),
        };
        Ok((format, path))
    }
}
