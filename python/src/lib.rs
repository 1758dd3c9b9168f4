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
/// boundary, its finished rows kept in the partial file) and waited for. `progress`, when
/// given, is called as progress(done, total) each time a scan has more points on disk.
/// `grid_name`, a (path, name) pair, names a grid file the package wrote (from a dict or TOML
/// text) in messages and records instead of its temporary path.
#[pyfunction]
#[pyo3(signature = (args, progress=None, grid_name=None))]
fn run(
    py: Python<'_>,
    args: Vec<String>,
    progress: Option<Py<PyAny>>,
    grid_name: Option<(std::path::PathBuf, String)>,
) -> PyResult<()> {
    let words = std::iter::once("gyroscan".to_string()).chain(args);
    let cli = gyroscan::cli::Cli::try_parse_from(words)
        .map_err(|e| GridError::new_err(e.to_string().trim_end().to_string()))?;
    let shared = gyroscan::cli::embed::embedded();
    shared.reset();
    *shared.grid_name.lock().unwrap_or_else(|e| e.into_inner()) = grid_name;
    let (result, interrupt, shown) = py.detach(|| {
        std::thread::scope(|s| {
            let command = s.spawn(move || gyroscan::cli::run(cli));
            let mut interrupt = None;
            let mut shown = (0, 0);
            while !command.is_finished() {
                std::thread::sleep(POLL);
                // Python's signal handlers run only with the GIL: take it briefly to see
                // whether a Ctrl-C came (KeyboardInterrupt), then ask the command to stop.
                if interrupt.is_some() {
                    continue;
                }
                let now = (shared.done.load(Ordering::SeqCst), shared.total.load(Ordering::SeqCst));
                let told = Python::attach(|py| {
                    py.check_signals()?;
                    match &progress {
                        Some(f) if now != shown && now.1 > 0 => f.call1(py, now).map(|_| ()),
                        _ => Ok(()),
                    }
                });
                match told {
                    Ok(()) => shown = now,
                    // A Ctrl-C, or the progress callback raised: stop the command either way.
                    Err(e) => {
                        shared.stop.store(SIGINT, Ordering::SeqCst);
                        interrupt = Some(e);
                    }
                }
            }
            (command.join(), interrupt, shown)
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    // The last chunk may have ended between two looks: the bar ends where the scan did.
    let last = (shared.done.load(Ordering::SeqCst), shared.total.load(Ordering::SeqCst));
    if let (Some(f), true) = (&progress, last != shown && last.1 > 0) {
        f.call1(py, last)?;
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

/// The TOML text of a grid given as a dict of the grid file's tables, its keys in the dict's
/// order (the order of `[axes]` is the grid's order): a `[section]` per table, each value
/// inline (`lambda = { from = -0.9, to = -0.86, steps = 5 }`), as a grid file is written.
#[pyfunction]
fn toml_of_dict(grid: &Bound<'_, PyAny>) -> PyResult<String> {
    let toml::Value::Table(top) = toml_value(grid, "grid")? else {
        return Err(GridError::new_err("grid: give a dict of the grid file's tables"));
    };
    let mut text = String::new();
    // Keys outside any table first, as TOML needs (the grid's parser names them).
    for (k, v) in top.iter().filter(|(_, v)| !v.is_table()) {
        text += &format!("{} = {}\n", key(k), inline(v));
    }
    for (section, v) in top.iter().filter(|(_, v)| v.is_table()) {
        text += &format!("[{}]\n", key(section));
        for (k, v) in v.as_table().into_iter().flatten() {
            text += &format!("{} = {}\n", key(k), inline(v));
        }
    }
    Ok(text)
}

/// A TOML key: bare where it may be, quoted otherwise.
fn key(k: &str) -> String {
    let bare =
        !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    match bare {
        true => k.to_string(),
        false => toml::Value::String(k.to_string()).to_string(),
    }
}

/// A TOML value on one line: tables inline, in their order.
fn inline(v: &toml::Value) -> String {
    match v {
        toml::Value::Table(t) => {
            let items: Vec<String> =
                t.iter().map(|(k, v)| format!("{} = {}", key(k), inline(v))).collect();
            format!("{{ {} }}", items.join(", "))
        }
        toml::Value::Array(a) => {
            format!("[{}]", a.iter().map(inline).collect::<Vec<_>>().join(", "))
        }
        other => other.to_string(),
    }
}

/// `v` (at `key`, for messages) as a TOML value: dicts, lists and tuples, bools, ints,
/// floats and strings.
fn toml_value(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
    if let Ok(d) = v.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, item) in d.iter() {
            let name: String = k.extract().map_err(|_| {
                GridError::new_err(format!("{key}: its keys must be strings, not {k}"))
            })?;
            let value = toml_value(&item, &format!("{key}.{name}"))?;
            table.insert(name, value);
        }
        return Ok(toml::Value::Table(table));
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        let i: i64 = v.extract().map_err(|_| {
            GridError::new_err(format!("{key} = {v}: out of range for a grid's integer"))
        })?;
        return Ok(toml::Value::Integer(i));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        let values = items.iter().map(|x| toml_value(x, key)).collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(values));
    }
    // numpy scalars and the like: an integer or a float if they say they are one.
    if let Ok(i) = v.call_method0("__index__").and_then(|i| i.extract::<i64>()) {
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(x) = v.call_method0("__float__").and_then(|f| f.extract::<f64>()) {
        return Ok(toml::Value::Float(x));
    }
    Err(GridError::new_err(format!(
        "{key} = {v}: a grid holds tables, lists, numbers, strings and booleans, not {}",
        v.get_type().name()?
    )))
}

/// The axes of a grid (its TOML text, such as a manifest's `grid_toml`), in grid order: the
/// JSON text of `{"axes": [{"key", "unit", "scale", "steps", "values"}], "refined": bool}`.
#[pyfunction]
fn grid_axes(text: &str) -> PyResult<String> {
    use gyroscan::grid::{Grid, Scale};
    let grid = Grid::from_toml(text).map_err(|e| GridError::new_err(e.to_string()))?;
    let axes: Vec<serde_json::Value> = grid
        .axes
        .iter()
        .map(|a| {
            let scale = match a.scale {
                Scale::Linear => "linear",
                Scale::Log => "log",
                Scale::List(_) => "list",
            };
            serde_json::json!({
                "key": a.param.key(),
                "unit": a.param.unit(),
                "scale": scale,
                "steps": a.steps,
                "values": a.values(),
            })
        })
        .collect();
    let doc = serde_json::json!({ "axes": axes, "refined": grid.refine.is_some() });
    Ok(doc.to_string())
}

#[pymodule]
fn _gyroscan(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GridError", m.py().get_type::<GridError>())?;
    m.add("GyroscanError", m.py().get_type::<GyroscanError>())?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(toml_of_dict, m)?)?;
    m.add_function(wrap_pyfunction!(grid_axes, m)?)?;
    Ok(())
}
