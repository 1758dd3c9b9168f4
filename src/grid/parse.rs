//! Grid file (TOML) → [`Grid`], with an error naming the key for everything that is off.

use toml::{Table, Value};

use super::param::Param;
use super::plan_keys::parse_integration;
use super::{Axis, Grid, Scale};
use crate::error::GridError;
use crate::physics::model::{Coupling, Physical};
use crate::physics::plan::InitialState;

/// Largest ring the grid accepts.
pub const MAX_N: usize = 1024;
/// Largest number of values of one axis.
pub const MAX_AXIS_STEPS: u64 = 1_000_000;

/// Keys the grid file accepts (see docs/grid.md).
pub const SECTIONS: [&str; 6] = ["model", "axes", "integration", "initial", "boundary", "refine"];
/// Keys of `[refine]`.
pub const REFINE_KEYS: [&str; 4] = ["levels", "on", "threshold", "max_points"];
/// Keys the grid file accepts in `[model]`: every [`Param`], and `masses` (one mass per
/// gyroscope, instead of `mass` and `mass_spread`).
pub const MODEL_KEYS: [&str; Param::ALL.len() + 1] = {
    let mut out = ["masses"; Param::ALL.len() + 1];
    let mut i = 0;
    while i < Param::ALL.len() {
        out[i] = Param::ALL[i].key();
        i += 1;
    }
    out
};
/// Keys the grid file accepts (see docs/grid.md).
pub const INITIAL_KEYS: [&str; 4] = ["x", "vx", "y", "vy"];
/// Keys the grid file accepts (see docs/grid.md).
pub const AXIS_KEYS: [&str; 4] = ["from", "to", "steps", "scale"];

pub(super) type Result<T> = std::result::Result<T, GridError>;

/// Parse and validate a grid file. A key error carries the line that sets the key.
pub fn parse(text: &str) -> Result<Grid> {
    parse_table(text).map_err(|e| match e {
        GridError::Key { key, line: None, message } => {
            let line = key_offset(text, &key).map(|o| line_of(text, o));
            GridError::Key { key, line, message }
        }
        e => e,
    })
}

fn parse_table(text: &str) -> Result<Grid> {
    let root: Table = text.parse().map_err(|e: toml::de::Error| syntax_error(text, &e))?;
    for key in root.keys() {
        if !SECTIONS.contains(&key.as_str()) {
            return Err(unknown_key("", key, &SECTIONS));
        }
    }
    let empty = Table::new();
    let section = |name: &str| -> Result<&Table> {
        match root.get(name) {
            None => Ok(&empty),
            Some(Value::Table(t)) => Ok(t),
            Some(v) => Err(GridError::key(
                name,
                format!("must be a table ([{name}]), got {}", type_name(v)),
            )),
        }
    };
    let model = section("model")?;
    let axes_table = section("axes")?;
    let integration_table = section("integration")?;

    let mut base = parse_model(model)?;
    let axes = parse_axes(axes_table, model, &base)?;
    let integration = parse_integration(integration_table)?;
    base.mass_seed = integration.seed;
    let swept = |p: Param| axes.iter().any(|a| a.param == p && a.steps > 1);
    if (swept(Param::N) || swept(Param::Coupling))
        && integration.sweep != crate::physics::plan::Sweep::None
    {
        return Err(GridError::key(
            "integration.sweep",
            "continues one ring along the last axis: it cannot be combined with an `n` or `coupling` axis",
        ));
    }
    let initial = match root.get("initial") {
        None => None,
        Some(_) => {
            if swept(Param::N) {
                return Err(GridError::key(
                    "initial",
                    "gives one state per gyroscope, which a grid with an `n` axis cannot: remove [initial] or the axis",
                ));
            }
            if integration.initial_conditions > 1 {
                return Err(GridError::key(
                    "integration.initial_conditions",
                    "needs the seeded random starts; with [initial] every start is the same: remove one of them",
                ));
            }
            if integration_table.contains_key("perturbation") {
                return Err(GridError::key(
                    "integration.perturbation",
                    "has no effect when [initial] gives the initial state: remove one of them",
                ));
            }
            Some(parse_initial(section("initial")?, base.n)?)
        }
    };
    let boundary = section("boundary")?;
    let mut boundary_tolerance = super::DEFAULT_BOUNDARY_TOLERANCE;
    for (key, v) in boundary {
        if key != "tolerance" {
            return Err(unknown_key("boundary", key, &["tolerance"]));
        }
        boundary_tolerance = number("boundary.tolerance", v)?;
        if boundary_tolerance <= 0.0 {
            return Err(GridError::key(
                "boundary.tolerance",
                format!("must be > 0 (a bracket width in lambda, N/m), got {boundary_tolerance}"),
            ));
        }
    }
    let refine = parse_refine(&root)?;
    if refine.is_some() && integration.sweep != crate::physics::plan::Sweep::None {
        return Err(GridError::key(
            "refine",
            "a map cannot refine itself along a sweep (its points depend on their neighbours along the last axis): drop [refine] or integration.sweep",
        ));
    }
    Ok(Grid { base, axes, plan: integration, initial, boundary_tolerance, refine })
}

/// `[refine]`, where the file has it. What `on` names and which axes are refined is checked
/// against the grid by [`crate::analyses::refine`].
fn parse_refine(root: &Table) -> Result<Option<super::Refine>> {
    let Some(v) = root.get("refine") else { return Ok(None) };
    let Value::Table(t) = v else {
        return Err(GridError::key(
            "refine",
            format!("must be a table ([refine]), got {}", type_name(v)),
        ));
    };
    for key in t.keys() {
        if !REFINE_KEYS.contains(&key.as_str()) {
            return Err(unknown_key("refine", key, &REFINE_KEYS));
        }
    }
    let levels = match t.get("levels") {
        Some(Value::Integer(k)) if (1..=super::MAX_REFINE_LEVELS as i64).contains(k) => *k as u32,
        Some(v) => {
            return Err(GridError::key(
                "refine.levels",
                format!("must be an integer from 1 to {}, got {v}", super::MAX_REFINE_LEVELS),
            ))
        }
        None => {
            return Err(GridError::key(
                "refine.levels",
                "is required: how many times to halve the spacing (1 to 12)",
            ))
        }
    };
    let on = match t.get("on") {
        None => "class".to_string(),
        Some(Value::String(s)) => s.clone(),
        Some(v) => {
            return Err(GridError::key(
                "refine.on",
                format!(
                    "must be a string (\"class\", \"pattern\" or a numeric column), got {}",
                    type_name(v)
                ),
            ))
        }
    };
    let threshold = t.get("threshold").map(|v| number("refine.threshold", v)).transpose()?;
    let on = match (on.as_str(), threshold) {
        ("class", None) => super::RefineOn::Class,
        ("pattern", None) => super::RefineOn::Pattern,
        ("class" | "pattern" | "status" | "floquet_kind" | "settled", Some(_)) => {
            return Err(GridError::key(
                "refine.threshold",
                format!("`{on}` is a categorical column: refine on it without a threshold, or name a numeric column"),
            ))
        }
        (name, Some(threshold)) => super::RefineOn::Column { name: name.to_string(), threshold },
        (name, None) => {
            return Err(GridError::key(
                "refine.threshold",
                format!("refining on the numeric column `{name}` needs a threshold (refine where it crosses it), e.g. threshold = 1e-3"),
            ))
        }
    };
    let max_points = match t.get("max_points") {
        None => None,
        Some(Value::Integer(k)) if *k >= 1 => Some(*k as u64),
        Some(v) => {
            return Err(GridError::key(
                "refine.max_points",
                format!("must be an integer >= 1, got {v}"),
            ))
        }
    };
    Ok(Some(super::Refine { levels, on, max_points }))
}

fn syntax_error(text: &str, e: &toml::de::Error) -> GridError {
    let offset = e.span().map(|s| s.start).unwrap_or(0).min(text.len());
    let before = &text[..offset];
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    GridError::Syntax {
        line: line_of(text, offset),
        column,
        message: e.message().trim().replace('\n', " "),
    }
}

/// 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Byte offset where the file sets the key `a.b[i].c`: the item of an array,
/// else the key itself; `None` where the file does not have it.
fn key_offset(text: &str, key: &str) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut value: &DeValue = &DeValue::Table(root.into_inner());
    let mut offset = None;
    for part in key.split('.') {
        let (name, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        let DeValue::Table(table) = value else { return None };
        let (k, v) = table.get_key_value(name)?;
        offset = Some(k.span().start);
        value = v.get_ref();
        for index in indices.split(['[', ']']).filter(|s| !s.is_empty()) {
            let DeValue::Array(items) = value else { return None };
            let item = items.get(index.parse::<usize>().ok()?)?;
            offset = Some(item.span().start);
            value = item.get_ref();
        }
    }
    offset
}

pub(super) fn type_name(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a datetime",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

pub(super) fn path(section: &str, key: &str) -> String {
    if section.is_empty() {
        key.to_string()
    } else {
        format!("{section}.{key}")
    }
}

/// Edit distance, for "did you mean".
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

pub(super) fn unknown_key(section: &str, key: &str, allowed: &[&str]) -> GridError {
    let best = allowed
        .iter()
        .map(|a| (distance(&key.to_lowercase(), &a.to_lowercase()), a))
        .min()
        .filter(|(d, _)| *d <= 2);
    let hint = match best {
        Some((_, a)) => format!(" (did you mean `{a}`?)"),
        None => String::new(),
    };
    let what = if section.is_empty() { "section" } else { "key" };
    GridError::key(
        path(section, key),
        format!("unknown {what}{hint}; allowed: {}", allowed.join(", ")),
    )
}

pub(super) fn number(key: &str, v: &Value) -> Result<f64> {
    let x = match v {
        Value::Float(f) => *f,
        Value::Integer(i) => *i as f64,
        other => {
            return Err(GridError::key(key, format!("must be a number, got {}", type_name(other))))
        }
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(GridError::key(key, format!("must be a finite number, got {x}")))
    }
}

pub(super) fn integer(key: &str, v: &Value, min: u64, max: u64) -> Result<u64> {
    let i = match v {
        Value::Integer(i) => *i,
        other => {
            return Err(GridError::key(
                key,
                format!("must be an integer from {min} to {max}, got {}", type_name(other)),
            ))
        }
    };
    if i < min as i64 || (i as u64) > max {
        return Err(GridError::key(
            key,
            format!("must be an integer from {min} to {max}, got {i}"),
        ));
    }
    Ok(i as u64)
}

fn numbers(key: &str, v: &Value) -> Result<Vec<f64>> {
    match v {
        Value::Array(items) => {
            items.iter().enumerate().map(|(i, item)| number(&format!("{key}[{i}]"), item)).collect()
        }
        other => Err(GridError::key(
            key,
            format!("must be an array of numbers, got {}", type_name(other)),
        )),
    }
}

fn checked(param: Param, key: &str, v: f64) -> Result<f64> {
    match param.check(v) {
        None => Ok(v),
        Some(msg) => Err(GridError::key(key, msg)),
    }
}

fn parse_model(t: &Table) -> Result<Physical> {
    for key in t.keys() {
        if !MODEL_KEYS.contains(&key.as_str()) {
            return Err(unknown_key("model", key, &MODEL_KEYS));
        }
    }
    let mut p = Physical::default();
    if let Some(v) = t.get("n") {
        p.n = integer("model.n", v, 2, MAX_N as u64)? as usize;
    }
    if let Some(v) = t.get("coupling") {
        p.coupling = coupling("model.coupling", v)?;
    }
    for param in Param::ALL.into_iter().filter(|p| !matches!(p, Param::N | Param::Coupling)) {
        if let Some(v) = t.get(param.key()) {
            let key = path("model", param.key());
            param.set(&mut p, checked(param, &key, number(&key, v)?)?);
        }
    }
    if let Some(v) = t.get("masses") {
        for other in ["mass", "mass_spread"] {
            if t.contains_key(other) {
                return Err(GridError::key(
                    "model.masses",
                    format!("sets every gyroscope's mass: remove `{other}` or `masses`"),
                ));
            }
        }
        let masses = numbers("model.masses", v)?;
        if masses.len() != p.n {
            return Err(GridError::key(
                "model.masses",
                format!("must list one mass per gyroscope (n = {}), got {}", p.n, masses.len()),
            ));
        }
        for (i, &m) in masses.iter().enumerate() {
            checked(Param::Mass, &format!("model.masses[{i}]"), m)?;
        }
        p.masses = Some(masses);
    }
    Ok(p)
}

fn coupling(key: &str, v: &Value) -> Result<Coupling> {
    v.as_str().and_then(Coupling::from_name).ok_or_else(|| {
        GridError::key(key, format!("must be \"bidirectional\" or \"unidirectional\", got {v}"))
    })
}

fn parse_axes(t: &Table, model: &Table, base: &Physical) -> Result<Vec<Axis>> {
    let keys: Vec<&str> = Param::ALL.iter().map(|p| p.key()).collect();
    let mut axes = Vec::new();
    for (key, v) in t {
        let param = match Param::from_key(key) {
            Some(p) => p,
            None if MODEL_KEYS.contains(&key.as_str()) => {
                return Err(GridError::key(
                    path("axes", key),
                    format!(
                        "cannot be swept; set it in [model]. Axes allowed: {}",
                        keys.join(", ")
                    ),
                ))
            }
            None => return Err(unknown_key("axes", key, &keys)),
        };
        let name = path("axes", key);
        if model.contains_key(key) {
            return Err(GridError::key(
                &name,
                format!("is also set in [model]; a swept parameter must not be fixed: remove `{key}` from [model]"),
            ));
        }
        if matches!(param, Param::Mass | Param::MassSpread | Param::N) && base.masses.is_some() {
            return Err(GridError::key(&name, "cannot be swept while [model] sets `masses`"));
        }
        if param == Param::Coupling {
            let names = match v {
                Value::Array(items) if !items.is_empty() => items,
                _ => {
                    return Err(GridError::key(
                        &name,
                        "must list topologies, e.g. [\"bidirectional\", \"unidirectional\"]",
                    ))
                }
            };
            let values = names
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    Ok(f64::from(coupling(&format!("{name}[{i}]"), x)? == Coupling::Unidirectional))
                })
                .collect::<Result<Vec<f64>>>()?;
            axes.push(Axis {
                param,
                from: values[0],
                to: values[values.len() - 1],
                steps: values.len(),
                scale: Scale::List(values),
            });
            continue;
        }
        let axis = parse_axis(param, &name, v)?;
        if param == Param::N {
            for x in axis.values() {
                if let Some(msg) = param.check(x) {
                    return Err(GridError::key(&name, format!("every ring size {msg}")));
                }
            }
        }
        axes.push(axis);
    }
    Ok(axes)
}

fn parse_axis(param: Param, name: &str, v: &Value) -> Result<Axis> {
    match v {
        Value::Array(_) => {
            let values = numbers(name, v)?;
            if values.is_empty() {
                return Err(GridError::key(name, "must list at least one value"));
            }
            if values.len() as u64 > MAX_AXIS_STEPS {
                return Err(GridError::key(name, format!("lists more than {MAX_AXIS_STEPS} values")));
            }
            for (i, &x) in values.iter().enumerate() {
                checked(param, &format!("{name}[{i}]"), x)?;
            }
            Ok(Axis { param, from: values[0], to: values[values.len() - 1], steps: values.len(), scale: Scale::List(values) })
        }
        Value::Table(t) => {
            for key in t.keys() {
                if !AXIS_KEYS.contains(&key.as_str()) {
                    return Err(unknown_key(name, key, &AXIS_KEYS));
                }
            }
            let need = |key: &str| -> Result<&Value> {
                t.get(key).ok_or_else(|| {
                    GridError::key(path(name, key), "is missing; a range axis needs from, to and steps")
                })
            };
            let from = number(&path(name, "from"), need("from")?)?;
            let to = number(&path(name, "to"), need("to")?)?;
            let steps = integer(&path(name, "steps"), need("steps")?, 1, MAX_AXIS_STEPS)? as usize;
            let scale = match t.get("scale") {
                None => Scale::Linear,
                Some(s) => match s.as_str() {
                    Some("linear") => Scale::Linear,
                    Some("log") => Scale::Log,
                    _ => {
                        return Err(GridError::key(
                            path(name, "scale"),
                            format!("must be \"linear\" or \"log\", got {s}"),
                        ))
                    }
                },
            };
            if scale == Scale::Log {
                for (key, x) in [("from", from), ("to", to)] {
                    if x <= 0.0 {
                        return Err(GridError::key(
                            path(name, key),
                            format!("a log axis needs both ends > 0, got {x}"),
                        ));
                    }
                }
            }
            checked(param, &path(name, "from"), from)?;
            checked(param, &path(name, "to"), to)?;
            Ok(Axis { param, from, to, steps, scale })
        }
        other => Err(GridError::key(
            name,
            format!(
                "must be {{ from, to, steps }} (optionally scale = \"log\") or a list of values, got {}",
                type_name(other)
            ),
        )),
    }
}

fn parse_initial(t: &Table, n: usize) -> Result<InitialState> {
    for key in t.keys() {
        if !INITIAL_KEYS.contains(&key.as_str()) {
            return Err(unknown_key("initial", key, &INITIAL_KEYS));
        }
    }
    let get = |key: &str| -> Result<Vec<f64>> {
        let name = path("initial", key);
        match t.get(key) {
            None => Ok(vec![0.0; n]),
            Some(v) => {
                let xs = numbers(&name, v)?;
                if xs.len() != n {
                    return Err(GridError::key(
                        name,
                        format!("must list one value per gyroscope (n = {n}), got {}", xs.len()),
                    ));
                }
                Ok(xs)
            }
        }
    };
    Ok(InitialState { x: get("x")?, vx: get("vx")?, y: get("y")?, vy: get("vy")? })
}
