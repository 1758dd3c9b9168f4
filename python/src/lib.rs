//! `gyroscan._gyroscan`: the engine under the Python package. It runs the command line's own
//! code (`gyroscan::cli`) with the GIL released, so that a scan from Python writes the bytes
//! the `gyroscan` binary writes; the package (`gyroscan/__init__.py`) reads them back as Arrow.

use std::sync::atomic::Ordering;

use clap::Parser;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

create_exception!(
    _gyroscan,
    GridError,
    PyValueError,
    "A bad grid or bad arguments: the message names the key (and its line) and the fix, as the command line's exit code 2 does."
);
create_exception!(
    _gyroscan,
    GyroscanError,
    PyRuntimeError,
    "A failure while running (a device error, an unwritable file): the command line's exit code 1."
);

/// Run `gyroscan ARGS...` in this process, the GIL released while it runs. Raises GridError
/// for bad input (exit code 2), GyroscanError for a failure while running (exit code 1), and
/// KeyboardInterrupt after a Ctrl-C: the command is asked to stop (a scan at its next chunk
/// boundary, its finished rows kept in the partial file) and waited for.
#[pyfunction]
fn run(py: Python<'_>, args: Vec<String>) -> PyResult<()> {
    let words = std::iter::once("gyroscan".to_string()).chain(args);
    let cli = gyroscan::cli::Cli::try_parse_from(words)
        .map_err(|e| GridError::new_err(e.to_string().trim_end().to_string()))?;
    let stop = gyroscan::cli::progress::embedded_stop();
    stop.store(0, Ordering::SeqCst);
    let (result, interrupt) = py.detach(|| {
        std::thread::scope(|s| {
            let command = s.spawn(move || gyroscan::cli::run(cli));
            let mut interrupt = None;
            while !command.is_finished() {
                std::thread::sleep(POLL);
                // Python's signal handlers run only with the GIL: take it briefly to see
                // whether a Ctrl-C came (KeyboardInterrupt), then ask the command to stop.
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        stop.store(SIGINT, Ordering::SeqCst);
                        interrupt = Some(e);
                    }
                }
            }
            (command.join(), interrupt)
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    let result = result.map_err(|_| GyroscanError::new_err("gyroscan panicked"))?;
    result.map_err(|e| match e.exit_code() {
        2 => GridError::new_err(e.to_string()),
        _ => GyroscanError::new_err(e.to_string()),
    })
}

/// How often a running command looks for a Ctrl-C.
const POLL: std::time::Duration = std::time::Duration::from_millis(50);

/// The number a SIGINT stores into the stop flag.
const SIGINT: usize = 2;

/// The TOML text of a grid given as the JSON text of a dict of the grid file's tables.
#[pyfunction]
fn toml_of_json(text: &str) -> PyResult<String> {
    let value: toml::Value =
        serde_json::from_str(text).map_err(|e| GridError::new_err(format!("grid dict: {e}")))?;
    toml::to_string(&value).map_err(|e| GridError::new_err(format!("grid dict: {e}")))
}

#[pymodule]
fn _gyroscan(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GridError", m.py().get_type::<GridError>())?;
    m.add("GyroscanError", m.py().get_type::<GyroscanError>())?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(toml_of_json, m)?)?;
    Ok(())
}
