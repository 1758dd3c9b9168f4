//! The scan grid: a base model, axes to sweep, the integration plan; expanded into parameter
//! points in grid order (the first axis varies slowest, the last fastest).

pub mod param;
mod parse;
mod plan_keys;
mod resolved;

pub use param::Param;
pub use parse::{AXIS_KEYS, INITIAL_KEYS, MAX_AXIS_STEPS, MAX_N, MODEL_KEYS, SECTIONS};
pub use plan_keys::{INTEGRATION_KEYS, MAX_WINDOWS, PLAN_KEYS};

use crate::error::GridError;
use crate::physics::model::Physical;
use crate::physics::plan::{InitialState, Plan};

/// The grid of `examples/adlambda.toml`, run by `gyroscan scan` without `--grid`.
pub const DEFAULT_GRID: &str = include_str!("../../examples/adlambda.toml");

/// Largest number of points in one grid.
pub const MAX_POINTS: usize = 100_000_000;

/// How an axis's values are spaced.
#[derive(Clone, Debug, PartialEq)]
pub enum Scale {
    Linear,
    Log,
    /// Values listed one by one.
    List(Vec<f64>),
}

/// One swept parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub param: Param,
    pub from: f64,
    pub to: f64,
    pub steps: usize,
    pub scale: Scale,
}

impl Axis {
    /// Value number `i` of `steps`; the ends are exactly `from` and `to`. An interior value
    /// of a linear axis is `from + i·(to − from)/(steps − 1)` computed in decimal from the
    /// shortest decimals of `from` and `to` and rounded once to the nearest f64 when that
    /// decimal terminates ([`linear_decimal`]), so a value on a round lattice prints and
    /// compares as that value: `lambda` from −0.9 to −0.5 in 41 steps has −0.68, not
    /// −0.6799999999999999. Other values (thirds, log axes) are the f64 formula moved to the
    /// shortest decimal within one ulp of it ([`clean`]).
    ///
    /// The values of an axis are computed once per thread and kept (`cached`): a scan asks
    /// for them at every point.
    pub fn value(&self, i: usize) -> f64 {
        match &self.scale {
            Scale::List(v) => v[i],
            _ if self.steps == 1 => self.from,
            _ => cached(self, i),
        }
    }

    /// [`Axis::value`] computed afresh.
    fn compute(&self, i: usize) -> f64 {
        if self.steps == 1 {
            return self.from;
        }
        if i == self.steps - 1 {
            return self.to;
        }
        let t = i as f64 / (self.steps - 1) as f64;
        match &self.scale {
            Scale::Linear => linear_decimal(self.from, self.to, i, self.steps - 1)
                .unwrap_or_else(|| clean(self.from + (self.to - self.from) * t)),
            Scale::Log => clean(self.from * (self.to / self.from).powf(t)),
            Scale::List(v) => v[i],
        }
    }

    pub fn values(&self) -> Vec<f64> {
        (0..self.steps).map(|i| self.value(i)).collect()
    }
}

/// Value `i` of `axis` (linear or log) from this thread's table of the values of the last few
/// axes asked for, keyed by everything the values depend on (scale, ends, steps).
fn cached(axis: &Axis, i: usize) -> f64 {
    type Key = (bool, u64, u64, usize);
    thread_local! {
        static TABLES: std::cell::RefCell<Vec<(Key, std::rc::Rc<Vec<f64>>)>> =
            const { std::cell::RefCell::new(Vec::new()) };
    }
    let key = (axis.scale == Scale::Log, axis.from.to_bits(), axis.to.to_bits(), axis.steps);
    let table = TABLES.with_borrow_mut(|tables| {
        if let Some((_, t)) = tables.iter().find(|(k, _)| *k == key) {
            return t.clone();
        }
        let t = std::rc::Rc::new((0..axis.steps).map(|k| axis.compute(k)).collect::<Vec<f64>>());
        if tables.len() == 16 {
            tables.remove(0);
        }
        tables.push((key, t.clone()));
        t
    });
    table[i]
}

/// `(from·(n − i) + to·i)/n` computed exactly from the shortest decimals of `from` and `to`,
/// then rounded once to the nearest f64, when that quotient is a terminating decimal (`n`'s
/// part left after cancelling has no prime factors but 2 and 5); `None` otherwise, or when the
/// digits do not fit in 128 bits.
pub fn linear_decimal(from: f64, to: f64, i: usize, n: usize) -> Option<f64> {
    // x = m·10^p from its shortest round-trip digits ("-6.8e-1": m = -68, p = -2).
    let decimal = |x: f64| -> Option<(i128, i32)> {
        let e = format!("{x:e}");
        let (mantissa, exp) = e.split_once('e')?;
        let exp: i32 = exp.parse().ok()?;
        let fraction = mantissa.split_once('.').map_or(0, |(_, f)| f.len()) as i32;
        Some((mantissa.replace('.', "").parse().ok()?, exp - fraction))
    };
    let (f, pf) = decimal(from)?;
    let (t, pt) = decimal(to)?;
    let p = pf.min(pt);
    let up = |m: i128, by: i32| m.checked_mul(10i128.checked_pow(u32::try_from(by).ok()?)?);
    let (f, t) = (up(f, pf - p)?, up(t, pt - p)?);
    let (n, i) = (n as i128, i as i128);
    let mut num = f.checked_mul(n - i)?.checked_add(t.checked_mul(i)?)?;
    let gcd = |mut a: i128, mut b: i128| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a.abs()
    };
    let g = gcd(num, n).max(1);
    num /= g;
    let mut den = n / g;
    // den = 2^a·5^b: multiply num and den by what makes den a power of ten.
    let (mut twos, mut fives) = (0u32, 0u32);
    while den % 2 == 0 {
        den /= 2;
        twos += 1;
    }
    while den % 5 == 0 {
        den /= 5;
        fives += 1;
    }
    if den != 1 {
        return None;
    }
    let k = twos.max(fives);
    num = num
        .checked_mul(2i128.checked_pow(k - twos)?)?
        .checked_mul(5i128.checked_pow(k - fives)?)?;
    format!("{num}e{}", p - k as i32).parse().ok()
}

/// `v`, or the neighbour of `v` (one ulp below or above) whose shortest decimal is round: at
/// most [`ROUND_DIGITS`] significant digits, fewer than `v`'s own. A value with no round
/// neighbour (a third, a seventh) is left as computed. The digits are Rust's shortest
/// round-trip ones, the same on every platform.
pub fn clean(v: f64) -> f64 {
    if !v.is_finite() || v == 0.0 {
        return v;
    }
    let digits = significant_digits;
    [v.next_down(), v.next_up()]
        .into_iter()
        .filter(|x| digits(*x) <= ROUND_DIGITS)
        .fold(v, |best, x| if digits(x) < digits(best) { x } else { best })
}

/// The significant digits of `x`'s shortest round-trip decimal (1 for 0.5, 16 for
/// −0.8866666666666667).
pub fn significant_digits(x: f64) -> usize {
    let e = format!("{:e}", x.abs());
    e.split('e').next().map_or(usize::MAX, |m| m.chars().filter(char::is_ascii_digit).count())
}

/// Most significant digits of a decimal [`clean`] calls round.
pub const ROUND_DIGITS: usize = 12;

/// A parsed, validated grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Model with every fixed parameter set; swept ones hold their `[model]` default.
    pub base: Physical,
    pub axes: Vec<Axis>,
    pub plan: Plan,
    pub initial: Option<InitialState>,
    /// `[boundary] tolerance`: bracket width in λ at which `gyroscan boundary` stops.
    pub boundary_tolerance: f64,
    /// `[refine]`: the map refines itself where the region changes (`gyroscan scan`).
    pub refine: Option<Refine>,
}

/// `[refine]` of a grid file: how a map refines itself.
#[derive(Clone, Debug, PartialEq)]
pub struct Refine {
    /// Levels beyond the grid's axes (level 0); each halves the spacing of every refined axis.
    pub levels: u32,
    /// What a cell is refined on.
    pub on: RefineOn,
    /// Most points evaluated in all.
    pub max_points: Option<u64>,
}

/// What makes a cell worth refining: its corner points differ in it.
#[derive(Clone, Debug, PartialEq)]
pub enum RefineOn {
    Class,
    /// The class or the pattern.
    Pattern,
    /// A numeric column crossing a threshold between corners.
    Column {
        name: String,
        threshold: f64,
    },
}

/// Most refinement levels.
pub const MAX_REFINE_LEVELS: u32 = 12;

/// Default of `[boundary] tolerance`.
pub const DEFAULT_BOUNDARY_TOLERANCE: f64 = 1e-5;

/// One parameter point: its axis values (in axis order) and the model there.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub coords: Vec<f64>,
    pub model: Physical,
}

impl Grid {
    /// Parse and validate the text of a grid file.
    pub fn from_toml(text: &str) -> Result<Grid, GridError> {
        let grid = parse::parse(text)?;
        let mut total: usize = 1;
        for axis in &grid.axes {
            total = total.saturating_mul(axis.steps);
        }
        if total > MAX_POINTS {
            return Err(GridError::key(
                "axes",
                format!("the grid has {total} points; at most {MAX_POINTS} are allowed per scan"),
            ));
        }
        let plan = &grid.plan;
        if grid.has_noise() && plan.transient == crate::physics::plan::Transient::Auto {
            return Err(GridError::key(
                "integration.transient",
                "\"auto\" judges a ring at rest when its motion repeats every period, which noise never lets it do: give transient_periods (a fixed transient) for a noisy grid",
            ));
        }
        let steps = (crate::physics::plan::longest_transient(plan) + plan.measure_periods)
            .saturating_mul(plan.steps_per_period as u64);
        if grid.has_noise() && steps >= u32::MAX as u64 {
            return Err(GridError::key(
                "integration.transient_periods",
                format!("with noise a run is at most {} RK4 steps (the noise counter is 32-bit), this one is {steps}: shorten the run", u32::MAX - 1),
            ));
        }
        Ok(grid)
    }

    /// The largest ring size of any point (the CSV has per-gyroscope columns up to it).
    pub fn max_n(&self) -> usize {
        self.n_axis_values().max().unwrap_or(self.base.n)
    }

    /// The ring sizes of the grid's points, ascending, each once: the values of its `n` axes,
    /// or the model's N without one.
    pub fn ring_sizes(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.n_axis_values().collect();
        if v.is_empty() {
            v.push(self.base.n);
        }
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The values of the grid's `n` axes (none without one). [`Grid::max_n`] is asked once per
    /// row of output, so it reads them without collecting.
    fn n_axis_values(&self) -> impl Iterator<Item = usize> + '_ {
        self.axes
            .iter()
            .filter(|a| a.param == Param::N)
            .flat_map(|a| a.values())
            .map(|v| v as usize)
    }

    /// Whether any point has sense-axis noise.
    pub fn has_noise(&self) -> bool {
        self.base.noise_d > 0.0
            || self
                .axes
                .iter()
                .any(|a| a.param == Param::NoiseD && a.values().iter().any(|&v| v > 0.0))
    }

    /// Number of parameter points.
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.steps).product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Point number `i` in grid order (row-major: the last axis varies fastest).
    pub fn point(&self, index: usize) -> Point {
        let mut i = index;
        let mut coords = vec![0.0; self.axes.len()];
        for (k, axis) in self.axes.iter().enumerate().rev() {
            coords[k] = axis.value(i % axis.steps);
            i /= axis.steps;
        }
        let mut model = self.base.clone();
        model.point = index as u64;
        for (axis, &v) in self.axes.iter().zip(&coords) {
            axis.param.set(&mut model, v);
        }
        Point { coords, model }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(text: &str) -> Grid {
        Grid::from_toml(text).unwrap()
    }

    fn err(text: &str) -> String {
        Grid::from_toml(text).unwrap_err().to_string()
    }

    #[test]
    fn expands_in_row_major_order_with_exact_ends() {
        let g = grid("[axes]\nA_d = { from = 1.0, to = 2.0, steps = 3 }\nlambda = [-1.0, 0.5]\n");
        assert_eq!(g.len(), 6);
        let pts: Vec<Vec<f64>> = (0..6).map(|i| g.point(i).coords).collect();
        assert_eq!(pts[0], vec![1.0, -1.0]);
        assert_eq!(pts[1], vec![1.0, 0.5]);
        assert_eq!(pts[2], vec![1.5, -1.0]);
        assert_eq!(pts[5], vec![2.0, 0.5]);
        assert_eq!(g.point(3).model.a_d, 1.5);
        assert_eq!(g.point(3).model.lambda, 0.5);
    }

    #[test]
    fn interior_values_on_a_round_lattice_print_as_that_decimal() {
        let g = grid("[axes]\nlambda = { from = -0.9, to = -0.5, steps = 41 }\n");
        assert_eq!(g.axes[0].value(22), -0.68);
        assert_eq!(crate::output::cell(g.axes[0].value(22)), "-0.68");
        // Every lattice (a + i·b)/10^k with a round step: each value is the f64 nearest its
        // decimal, whatever the ends and the number of steps.
        for k in 1..=6 {
            let scale = 10f64.powi(k);
            for (a, b, steps) in
                [(-900, 10, 41), (0, 1, 101), (3, 7, 64), (-5, 3, 33), (1, 1, 1000)]
            {
                let value = |i: i64| (a + i * b) as f64 / scale;
                let axis = Axis {
                    param: Param::Lambda,
                    from: value(0),
                    to: value(steps - 1),
                    steps: steps as usize,
                    scale: Scale::Linear,
                };
                for i in 0..steps {
                    assert_eq!(
                        axis.value(i as usize),
                        value(i),
                        "k = {k}, a = {a}, b = {b}, i = {i}"
                    );
                }
            }
        }
        // A value off any round lattice is not moved: thirds and sevenths stay as computed,
        // though -0.882857142857143 (15 digits) is one ulp from -0.8828571428571429.
        let third =
            Axis { param: Param::Lambda, from: 0.0, to: 1.0, steps: 4, scale: Scale::Linear };
        assert_eq!(third.value(1), 1.0 / 3.0);
        assert_eq!(third.value(2), 2.0 / 3.0);
        let seventh =
            Axis { param: Param::Lambda, from: -0.9, to: -0.86, steps: 8, scale: Scale::Linear };
        assert_eq!(seventh.value(3), -0.9 + (-0.86 - -0.9) * (3.0 / 7.0));
        assert_eq!(crate::output::cell(seventh.value(3)), "-0.8828571428571429");
        // A log axis through a round value lands on it: 1e-4 · 100^0.5.
        let log = Axis { param: Param::AD, from: 1e-4, to: 1e-2, steps: 3, scale: Scale::Log };
        assert_eq!(log.value(1), 1e-3);
        assert_eq!(clean(0.0010000000000000002), 0.001);
    }

    #[test]
    fn ring_size_and_topology_axes_set_the_model() {
        let g = grid("[axes]\nn = [3, 8]\ncoupling = [\"bidirectional\", \"unidirectional\"]\n");
        assert_eq!(g.len(), 4);
        assert_eq!(g.max_n(), 8);
        let p = g.point(3).model;
        assert_eq!((p.n, p.coupling), (8, crate::physics::model::Coupling::Unidirectional));
        assert_eq!(g.point(1).model.coupling, crate::physics::model::Coupling::Unidirectional);
        assert_eq!(g.point(1).model.n, 3);
        assert_eq!(crate::output::axis_cell(Param::Coupling, 1.0), "unidirectional");
    }

    #[test]
    fn log_axis_is_geometric() {
        let g = grid("[axes]\nA_d = { from = 1e-4, to = 1e-2, steps = 3, scale = \"log\" }\n");
        let v = g.axes[0].values();
        assert_eq!(v[0], 1e-4);
        assert!((v[1] - 1e-3).abs() < 1e-15);
        assert_eq!(v[2], 1e-2);
    }

    #[test]
    fn model_defaults_are_table_one() {
        let g = grid("");
        assert_eq!(g.base, Physical::default());
        assert_eq!(g.len(), 1);
    }

    #[test]
    fn errors_name_the_key() {
        assert!(
            err("[axes]\nlambda = { from = 0, to = 1, steps = 0 }").contains("`axes.lambda.steps`")
        );
        assert!(err("[model]\nlamda = 1").contains("did you mean `lambda`?"));
        assert!(err("[model]\nomega_z = 1").contains("did you mean `Omega_z`?"));
        assert!(err("[model]\nmass = -1e-9")
            .contains("`model.mass` (line 2): must be a finite number > 0"));
        assert!(err("[model]\nn = 3\nmasses = [1e-9, 1e-9]").contains("`model.masses`"));
        assert!(err("[axes]\nA_d = { from = 0, to = 1, steps = 2, scale = \"log\" }")
            .contains("`axes.A_d.from`"));
        assert!(err("[model]\nn = 1").contains("`model.n`"));
        assert!(err("[model]\nlambda = 1\n[axes]\nlambda = [1]").contains("is also set in [model]"));
        assert!(err("[model]\nn = \"3\"").contains("must be an integer"));
        assert!(
            err("[integration]\nsteps_per_period = 2.5").contains("`integration.steps_per_period`")
        );
        assert!(err("[axes]\nmasses = [2, 3]").contains("cannot be swept"));
        assert!(err("[axes]\nn = [2, 3.5]")
            .contains("`axes.n[1]` (line 2): must be an integer from 2 to"));
        assert!(err("[axes]\nn = { from = 2, to = 5, steps = 3 }")
            .contains("`axes.n` (line 2): every ring size must be an integer"));
        assert!(err("[axes]\ncoupling = [\"both\"]").contains("`axes.coupling[0]`"));
        assert!(err("[axes]\nn = [3, 4]\n[initial]\nx = [0, 0, 0]").contains("`initial`"));
        assert!(err("[integration]\nwindows = 300").contains("`integration.windows`"));
        assert!(err("[integration]\nrealizations = 2\ninitial_conditions = 2")
            .contains("`integration.realizations`"));
        assert!(err("[model]\nnoise_D = -1").contains("`model.noise_D`"));
        assert!(err("[integration]\nsweep = \"up\"\ncompare_uncoupled = true")
            .contains("`integration.compare_uncoupled`"));
        assert!(err("[model]\ntau_c = 0").contains("`model.tau_c`"));
        assert!(err("[model]\nA_d = nan").contains("finite"));
        assert!(err("[model\n").starts_with("TOML syntax error at line 1"));
        assert!(err("[integration]\ninitial_conditions = 4\n[initial]\nx = [0, 0, 0]")
            .contains("`integration.initial_conditions`"));
        assert!(err("[integration]\nfloquet = 1")
            .contains("`integration.floquet` (line 2): must be true or false"));
        assert!(err("[boundary]\ntolerance = 0").contains("`boundary.tolerance`"));
        assert!(err("[integration]\nsweep = \"sideways\"").contains("`integration.sweep`"));
        assert!(err("[boundary]\ntolerence = 1e-6").contains("did you mean `tolerance`?"));
    }
}
