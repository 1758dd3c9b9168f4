//! Errors the library reports; each message says what to fix.

use std::path::PathBuf;

/// A grid file that cannot be used, with the key at fault.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    #[error("TOML syntax error at line {line}, column {column}: {message}")]
    Syntax { line: usize, column: usize, message: String },
    /// `line` is the file line that sets the key, where the file has it
    /// (a missing key has none).
    #[error("`{key}`{}: {message}", at_line(*line))]
    Key { key: String, line: Option<usize>, message: String },
}

fn at_line(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}

impl GridError {
    pub fn key(key: impl Into<String>, message: impl Into<String>) -> Self {
        GridError::Key { key: key.into(), line: None, message: message.into() }
    }
}

/// Every failure of a gyroscan command, split by who has to act.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The grid file is wrong: exit code 2.
    #[error("grid file {path}: {source}")]
    Grid { path: String, source: GridError },
    /// A command-line choice is wrong: exit code 2.
    #[error("{0}")]
    Usage(String),
    /// Reading or writing a file failed: exit code 1.
    #[error("{what} {path}: {source}")]
    Io { what: &'static str, path: PathBuf, source: std::io::Error },
    /// The requested backend cannot run here: exit code 1.
    #[error("{0}")]
    Backend(String),
    /// No GPU adapter's name contains the one asked for: exit code 2.
    #[error("no GPU adapter's name contains `{want}`; adapters here: {}", adapters.join(", "))]
    NoSuchAdapter { want: String, adapters: Vec<String> },
    /// A two-axis picture (`what`: which) of rows that vary along another axis too: exit
    /// code 2.
    #[error("{what}: `{axis}` takes {} values here ({}); plot a grid whose other axes hold one value each", values.len(), values.join(", "))]
    NeedsWhere { what: String, axis: String, values: Vec<String> },
    /// The output of a scan has an unfinished scan beside it that this run cannot take over:
    /// exit code 2.
    #[error("{0}")]
    Unfinished(Unfinished),
    /// Stopped by a signal (`signal`: its name) at a chunk boundary: exit code 128 + `number`
    /// (130 for SIGINT, 143 for SIGTERM).
    #[error("stopped by {signal}: {message}")]
    Interrupted { signal: &'static str, number: u8, message: String },
}

/// Why a scan will not write over, or continue, the partial CSV beside its output.
#[derive(Debug, thiserror::Error)]
pub enum Unfinished {
    /// One is there, and this run was not asked to resume it.
    #[error("an unfinished scan of {} is at {}: resume it, or delete that file to start again", out.display(), partial.display())]
    Exists { out: PathBuf, partial: PathBuf },
    /// Resuming, but the record of what it belongs to is missing or unreadable.
    #[error("{} is missing or unreadable, so {} cannot be trusted; delete it to start again", record.display(), partial.display())]
    NoRecord { record: PathBuf, partial: PathBuf },
    /// Resuming, but it was written for another grid or shard.
    #[error("{} was written for another grid or shard ({recorded} against {expected}); delete it or run the grid it belongs to", partial.display())]
    Foreign { partial: PathBuf, recorded: String, expected: String },
    /// Resuming on another backend, adapter or precision than the rows already there.
    #[error("{} holds {rows} rows computed on {recorded}, and this run computes on {now}; resume on {recorded}, or allow the mix (the manifest then records which rows came from which)", partial.display())]
    Mixed { partial: PathBuf, rows: usize, recorded: String, now: String },
    /// Resuming, but it does not start with this scan's header.
    #[error("{} does not start with this scan's header; delete it to start again", partial.display())]
    Header { partial: PathBuf },
}

impl Error {
    /// Process exit code: 2 for bad input, 1 for a runtime failure.
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Grid { .. }
            | Error::Usage(_)
            | Error::NoSuchAdapter { .. }
            | Error::NeedsWhere { .. }
            | Error::Unfinished(_) => 2,
            Error::Io { .. } | Error::Backend(_) => 1,
            Error::Interrupted { number, .. } => 128 + number,
        }
    }
}
