//! The `[integration]` section, declared once: each key's name, the values it takes and the
//! field of [`Plan`] it sets. The parser, the list of accepted keys and the resolved writer are
//! all derived from [`PLAN_KEYS`]; the defaults are [`Plan::default`]'s. The rules that tie
//! two keys together (windows and measure_periods, sweeps and ensembles) follow the table in
//! [`parse_integration`].

use std::fmt::Write;

use toml::{Table, Value};

use super::parse::{integer, number, path, type_name, unknown_key, Result};
use super::resolved::float;
use crate::error::GridError;
use crate::physics::plan::{Plan, Sweep, Transient, CHUNK_STEPS, SHOOT_TRANSIENT_PERIODS};

/// One `[integration]` key.
pub struct PlanKey {
    pub name: &'static str,
    kind: Kind,
}

/// What a key takes, and how it reads and sets its field of [`Plan`].
enum Kind {
    /// An integer from `min` to `max`.
    Int {
        min: u64,
        max: u64,
        get: fn(&Plan) -> u64,
        set: fn(&mut Plan, u64),
    },
    /// A number ≥ 0, `what` being its unit for the error message.
    NonNegative {
        what: &'static str,
        get: fn(&Plan) -> f64,
        set: fn(&mut Plan, f64),
    },
    Bool {
        get: fn(&Plan) -> bool,
        set: fn(&mut Plan, bool),
    },
    /// One of `names`, `hint` saying what they mean.
    Choice {
        names: &'static [&'static str],
        hint: &'static str,
        get: fn(&Plan) -> usize,
        set: fn(&mut Plan, usize),
    },
}

const SWEEPS: [Sweep; 3] = [Sweep::None, Sweep::Up, Sweep::Down];
const TRANSIENTS: [Transient; 3] = [Transient::Fixed, Transient::Auto, Transient::Shoot];

/// Every `[integration]` key, in the order the resolved grid writes them.
pub const PLAN_KEYS: [PlanKey; 15] = [
    PlanKey {
        name: "steps_per_period",
        kind: Kind::Int {
            min: 4,
            max: 100_000,
            get: |p| p.steps_per_period as u64,
            set: |p, v| p.steps_per_period = v as u32,
        },
    },
    PlanKey {
        name: "transient_periods",
        kind: Kind::Int {
            min: 0,
            max: 1_000_000_000,
            get: |p| p.transient_periods,
            set: |p, v| p.transient_periods = v,
        },
    },
    PlanKey {
        name: "transient",
        kind: Kind::Choice {
            names: &["fixed", "auto", "shoot"],
            hint: "transient_periods for every ring, each ring until it settles, or a short transient and Newton on the period map",
            get: |p| TRANSIENTS.iter().position(|&t| t == p.transient).expect("a transient"),
            set: |p, i| p.transient = TRANSIENTS[i],
        },
    },
    PlanKey {
        name: "settle_tolerance",
        kind: Kind::NonNegative {
            what: "a distance in units of the length scale L",
            get: |p| p.settle_tolerance,
            set: |p, v| p.settle_tolerance = v,
        },
    },
    PlanKey {
        name: "min_transient_periods",
        kind: Kind::Int {
            min: 0,
            max: 1_000_000_000,
            get: |p| p.min_transient_periods,
            set: |p, v| p.min_transient_periods = v,
        },
    },
    PlanKey {
        name: "max_transient_periods",
        kind: Kind::Int {
            min: 1,
            max: 1_000_000_000,
            get: |p| p.max_transient_periods,
            set: |p, v| p.max_transient_periods = v,
        },
    },
    PlanKey {
        name: "measure_periods",
        kind: Kind::Int {
            min: 2,
            max: 1_000_000_000,
            get: |p| p.measure_periods,
            set: |p, v| p.measure_periods = v,
        },
    },
    PlanKey {
        name: "seed",
        kind: Kind::Int { min: 0, max: i64::MAX as u64, get: |p| p.seed, set: |p, v| p.seed = v },
    },
    PlanKey {
        name: "perturbation",
        kind: Kind::NonNegative {
            what: "a fraction of the length scale",
            get: |p| p.perturbation,
            set: |p, v| p.perturbation = v,
        },
    },
    PlanKey { name: "floquet", kind: Kind::Bool { get: |p| p.floquet, set: |p, v| p.floquet = v } },
    PlanKey {
        name: "initial_conditions",
        kind: Kind::Int {
            min: 1,
            max: 1024,
            get: |p| p.initial_conditions as u64,
            set: |p, v| p.initial_conditions = v as u32,
        },
    },
    PlanKey {
        name: "sweep",
        kind: Kind::Choice {
            names: &["none", "up", "down"],
            hint: "along the last axis",
            get: |p| SWEEPS.iter().position(|&s| s == p.sweep).expect("a sweep"),
            set: |p, i| p.sweep = SWEEPS[i],
        },
    },
    PlanKey {
        name: "windows",
        kind: Kind::Int {
            min: 2,
            max: MAX_WINDOWS,
            get: |p| p.windows as u64,
            set: |p, v| p.windows = v as u32,
        },
    },
    PlanKey {
        name: "realizations",
        kind: Kind::Int {
            min: 1,
            max: 100_000,
            get: |p| p.realizations as u64,
            set: |p, v| p.realizations = v as u32,
        },
    },
    PlanKey {
        name: "compare_uncoupled",
        kind: Kind::Bool { get: |p| p.compare_uncoupled, set: |p, v| p.compare_uncoupled = v },
    },
];

/// Most measurement windows per run.
pub const MAX_WINDOWS: u64 = 1000;

/// The names of [`PLAN_KEYS`].
pub const INTEGRATION_KEYS: [&str; PLAN_KEYS.len()] = {
    let mut out = [""; PLAN_KEYS.len()];
    let mut i = 0;
    while i < PLAN_KEYS.len() {
        out[i] = PLAN_KEYS[i].name;
        i += 1;
    }
    out
};

/// `"none", "up" or "down"`.
fn choices(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("\"{n}\"")).collect();
    match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

impl PlanKey {
    /// Set this key's field of `plan` from the grid file's value `v`.
    fn parse(&self, v: &Value, plan: &mut Plan) -> Result<()> {
        let key = path("integration", self.name);
        match self.kind {
            Kind::Int { min, max, set, .. } => set(plan, integer(&key, v, min, max)?),
            Kind::NonNegative { what, set, .. } => {
                let x = number(&key, v)?;
                if x < 0.0 {
                    return Err(GridError::key(key, format!("must be >= 0 ({what}), got {x}")));
                }
                set(plan, x)
            }
            Kind::Bool { set, .. } => set(
                plan,
                v.as_bool().ok_or_else(|| {
                    GridError::key(&key, format!("must be true or false, got {}", type_name(v)))
                })?,
            ),
            Kind::Choice { names, hint, set, .. } => {
                let i = v.as_str().and_then(|s| names.iter().position(|n| *n == s));
                let i = i.ok_or_else(|| {
                    GridError::key(&key, format!("must be {} ({hint}), got {v}", choices(names)))
                })?;
                set(plan, i)
            }
        }
        Ok(())
    }

    /// `name = value` as the resolved grid writes it.
    fn write(&self, plan: &Plan, w: &mut String) {
        let value = match self.kind {
            Kind::Int { get, .. } => get(plan).to_string(),
            Kind::NonNegative { get, .. } => float(get(plan)),
            Kind::Bool { get, .. } => get(plan).to_string(),
            Kind::Choice { names, get, .. } => format!("\"{}\"", names[get(plan)]),
        };
        writeln!(w, "{} = {value}", self.name).unwrap();
    }
}

/// The `[integration]` table of a grid file as a [`Plan`]: every key of [`PLAN_KEYS`] it sets,
/// the defaults for the others, then the rules between keys.
pub fn parse_integration(t: &Table) -> Result<Plan> {
    for key in t.keys() {
        if !INTEGRATION_KEYS.contains(&key.as_str()) {
            return Err(unknown_key("integration", key, &INTEGRATION_KEYS));
        }
    }
    let mut plan = Plan::default();
    for key in &PLAN_KEYS {
        if let Some(v) = t.get(key.name) {
            key.parse(v, &mut plan)?;
        }
    }
    if plan.transient == Transient::Auto && t.contains_key("transient_periods") {
        return Err(GridError::key(
            "integration.transient_periods",
            "fixes the transient; with transient = \"auto\" give min_transient_periods and max_transient_periods instead",
        ));
    }
    // `shoot` integrates as `auto` does where Newton cannot settle a ring.
    if plan.transient != Transient::Fixed {
        if plan.settle_tolerance <= 0.0 || !plan.settle_tolerance.is_finite() {
            return Err(GridError::key(
                "integration.settle_tolerance",
                format!("must be a positive distance (units of L), got {}", plan.settle_tolerance),
            ));
        }
        if plan.min_transient_periods > plan.max_transient_periods {
            return Err(GridError::key(
                "integration.min_transient_periods",
                format!(
                    "is {}, more than max_transient_periods = {}: lower it or raise the cap",
                    plan.min_transient_periods, plan.max_transient_periods
                ),
            ));
        }
        if plan.steps_per_period as u64 > CHUNK_STEPS {
            return Err(GridError::key(
                "integration.steps_per_period",
                format!("with transient = \"{}\" at most {CHUNK_STEPS} (the settle check runs per dispatch of whole periods)", if plan.transient == Transient::Auto { "auto" } else { "shoot" }),
            ));
        }
    }
    if plan.transient == Transient::Shoot {
        // A periodic orbit needs a short wait and a window of whole periods, one per window.
        if !t.contains_key("transient_periods") {
            plan.transient_periods = SHOOT_TRANSIENT_PERIODS;
        }
        if !t.contains_key("measure_periods") {
            plan.measure_periods = plan.windows as u64;
        }
    }
    if plan.windows as u64 > plan.measure_periods {
        return Err(GridError::key(
            "integration.windows",
            format!(
                "cuts measure_periods = {} into {} windows; at most one window per period: lower `windows` or raise `measure_periods`",
                plan.measure_periods, plan.windows
            ),
        ));
    }
    if plan.realizations > 1 && plan.initial_conditions > 1 {
        return Err(GridError::key(
            "integration.realizations",
            "already gives every realization its own seeded start (seed + r); remove `initial_conditions`",
        ));
    }
    if plan.compare_uncoupled && plan.sweep != Sweep::None {
        return Err(GridError::key(
            "integration.compare_uncoupled",
            "cannot be combined with `sweep` (a sweep is one continuation): remove one of them",
        ));
    }
    if plan.realizations > 1 && plan.sweep != Sweep::None {
        return Err(GridError::key(
            "integration.realizations",
            "cannot be combined with `sweep` (a sweep is one continuation): remove one of them",
        ));
    }
    Ok(plan)
}

/// The `[integration]` section of the resolved grid: every key written out, but
/// `perturbation` where an explicit `[initial]` state makes it meaningless (and refused), and
/// `transient_periods` under `transient = "auto"` (refused there).
pub fn write_integration(plan: &Plan, explicit_start: bool, w: &mut String) {
    writeln!(w, "\n[integration]").unwrap();
    let auto = plan.transient == Transient::Auto;
    let skip = |k: &PlanKey| {
        (explicit_start && k.name == "perturbation") || (auto && k.name == "transient_periods")
    };
    for key in PLAN_KEYS.iter().filter(|k| !skip(k)) {
        key.write(plan, w);
    }
}
