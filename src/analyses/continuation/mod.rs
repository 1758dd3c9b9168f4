//! Continuation of the ring's periodic orbits (`gyroscan continue`): branches of fixed points of
//! the stroboscopic map P (one drive period of the scan's own RK4, so a branch point found here
//! is the one the scan's classes show), followed in a model parameter by pseudo-arclength, with
//! the stability of every point and its special points located.
//!
//! A point is x = (u, p): the state u at a period start and the parameter p. The corrector is
//! Newton on P(u; p) − u = 0 with the arclength condition t · (x − x̂) = 0 (x̂ the predictor
//! x + ds t), its Jacobian [M − I, ∂P/∂p; tᵀ] from the monodromy matrix M (the variational
//! equations, [`crate::physics::floquet::period_map`]) and a central difference for ∂P/∂p. The step grows
//! after quick corrections and halves after failed ones. Between two points the multipliers
//! outside the unit circle are counted (real above +1, real below −1, complex): a change of the
//! first is a branch point `BP` (a fold `LP` where the tangent's p component changes sign
//! instead), of the second a period doubling `PD`, of the third a torus `NS`; each is located by
//! bisection along the arc to [`LOCATE_TOL`] in p.

mod corrector;
mod fold;
mod locus;
mod switch;

use nalgebra::Complex;

pub use corrector::follow;
pub use fold::follow_fold;
pub use locus::{follow_locus, locus_table, Locus};
pub use switch::switch;

use crate::engine::orbit::{at, Batcher};
use crate::grid::{Grid, Param};
use crate::physics::floquet::Floquet;
use crate::physics::integrate::integrate;
use crate::physics::model::Physical;
use crate::physics::observables::Observables;
use crate::physics::plan::{initial_state, Plan, Transient};

/// How far in p a special point is located.
pub const LOCATE_TOL: f64 = 1e-9;

/// Limits of one branch.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub max_points: usize,
    /// Most branches per row (the first followed and those switched onto at branch points).
    pub max_branches: usize,
    /// First and smallest arclength step, and the largest step in the parameter.
    pub ds: f64,
    pub ds_min: f64,
    pub ds_max: f64,
}

impl Settings {
    /// Steps for a parameter range of width `width`.
    pub fn for_range(width: f64, max_points: usize) -> Settings {
        Settings {
            max_points,
            max_branches: 16,
            ds: width / 200.0,
            ds_min: width * 1e-9,
            ds_max: width / 40.0,
        }
    }
}

/// What a point of a branch is.
#[derive(Clone, Debug, PartialEq)]
pub enum PointType {
    Regular,
    /// A real multiplier through +1 where the branch does not turn.
    Bp,
    /// The branch turns in p (a fold).
    Lp,
    /// A real multiplier through −1.
    Pd,
    /// A complex pair through the unit circle.
    Ns,
    /// The branch ends here, for the reason given.
    End(String),
}

impl PointType {
    pub fn name(&self) -> &'static str {
        match self {
            PointType::Regular => "",
            PointType::Bp => "BP",
            PointType::Lp => "LP",
            PointType::Pd => "PD",
            PointType::Ns => "NS",
            PointType::End(_) => "end",
        }
    }
}

/// One point of a branch.
#[derive(Clone, Debug)]
pub struct OrbitPoint {
    pub param: f64,
    /// Dimensionless state at a period start.
    pub state: Vec<f64>,
    pub multipliers: Vec<Complex<f64>>,
    /// Under what relative imaginary part a multiplier counts as real: f64 or f32 Jacobians.
    pub real_tol: f64,
    pub point_type: PointType,
}

impl OrbitPoint {
    pub fn floquet(&self) -> Floquet {
        crate::physics::floquet::leading_of(self.multipliers.iter(), self.real_tol)
    }

    pub fn stable(&self) -> bool {
        self.multipliers.iter().all(|z| z.norm() < 1.0)
    }
}

/// A followed branch: where it started, its points, why it ended.
#[derive(Clone, Debug)]
pub struct Branch {
    /// `scan` (the orbit a scan settles on at the range's first value), `synchronized` (the
    /// exactly symmetric one) or `BP` (switched onto at a branch point of `parent`).
    pub start: &'static str,
    /// The branch (of the same row) whose branch point this one leaves.
    pub parent: Option<usize>,
    pub points: Vec<OrbitPoint>,
    pub end: String,
    /// The symmetry the branch was held in.
    pub symmetry: Symmetry,
}

/// The symmetry a branch is held in while it is followed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Symmetry {
    /// Pairs of gyroscopes held equal.
    pub equal: Vec<(usize, usize)>,
    /// σ of the half-period symmetry u(t + T/2) = −σ u(t) (gyroscope j goes to `σ[j]`).
    pub half: Option<Vec<usize>>,
}

/// What every branch of one row is followed with: the row's model, the parameter, the plan,
/// the limits, and where the Jacobians come from (None: f64 on the row's own thread).
#[derive(Clone, Copy)]
pub struct Row<'a> {
    pub base: &'a Physical,
    pub param: Param,
    pub plan: &'a Plan,
    pub settings: Settings,
    pub jac: Option<&'a Batcher<'a>>,
}

/// The orbit observables of a point: its one-period lock-in values, as the scan defines them.
pub fn observables(base: &Physical, param: Param, plan: &Plan, p: &OrbitPoint) -> Observables {
    let g = Plan {
        transient: Transient::Fixed,
        transient_periods: 0,
        measure_periods: 2,
        windows: 2,
        ..plan.clone()
    };
    integrate::<f64>(&at(base, param, p.param), &g, &p.state)
}

/// The branches of one row of `grid` (its point `index`, whose `param` coordinate is the
/// range's first value): from the orbit a scan settles on there, and from the synchronized
/// orbit when that is another one.
pub fn branches(grid: &Grid, index: usize, param: Param, settings: Settings) -> Vec<Branch> {
    branches_on(grid, index, param, settings, None)
}

/// [`branches`] with the Jacobians of `jac` (batched with other rows on a backend) where given.
pub fn branches_on(
    grid: &Grid,
    index: usize,
    param: Param,
    settings: Settings,
    jac: Option<&Batcher>,
) -> Vec<Branch> {
    let axis = grid.axes.iter().find(|a| a.param == param).expect("the continued axis");
    let (from, to) = (axis.from, axis.to);
    let base = at(&grid.point(index).model, param, from);
    let plan = &grid.plan;
    let scan = integrate::<f64>(&base, plan, &initial_state(&base, plan, grid.initial.as_ref()));
    let row = Row { base: &base, param, plan, settings, jac };
    let mut out = Vec::new();
    if !scan.final_state.is_empty() {
        out.push(follow(&row, &scan.final_state, (from, to), "scan"));
    }
    let sync = crate::engine::orbit::synchronized_orbit(&base, plan);
    let same = out
        .first()
        .and_then(|b: &Branch| b.points.first())
        .is_some_and(|p| p.state.iter().zip(&sync).all(|(a, b)| (a - b).abs() < 1e-6));
    if !same && !sync.is_empty() {
        out.push(follow(&row, &sync, (from, to), "synchronized"));
    }
    // Branch switching at every BP of every branch followed, new ones included, each branch
    // point once (the same BP met again on another branch is not switched twice), up to
    // `max_branches` branches in the row.
    let range = (from.min(to), from.max(to));
    let mut done: Vec<OrbitPoint> = Vec::new();
    let mut k = 0;
    while k < out.len() {
        let bps: Vec<OrbitPoint> =
            out[k].points.iter().filter(|p| p.point_type == PointType::Bp).cloned().collect();
        for p in bps {
            if done.iter().any(|d| same_point(d, &p)) {
                continue;
            }
            if out.len() >= settings.max_branches {
                out[k].end += &format!(
                    "; its BP at {} = {} not switched at: the limit of {} branches per row",
                    param.key(),
                    p.param,
                    settings.max_branches
                );
                continue;
            }
            out.extend(switch(&row, &p, range, k));
            done.push(p);
        }
        k += 1;
    }
    out
}

/// Whether two points are the same orbit at the same parameter.
fn same_point(a: &OrbitPoint, b: &OrbitPoint) -> bool {
    let scale = a.state.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
    (a.param - b.param).abs() < 1e-7
        && a.state.iter().zip(&b.state).all(|(x, y)| (x - y).abs() < 1e-6 * scale)
}

/// The CSV of `gyroscan continue`: one row per point of every branch of every row, in order.
/// `rows` holds each row's grid point index and its branches.
pub fn table(grid: &Grid, param: Param, rows: &[(usize, Vec<Branch>)]) -> crate::output::Table {
    use crate::output::{axis_cell, cell};
    let n = grid.max_n();
    let others: Vec<&crate::grid::Axis> = grid.axes.iter().filter(|a| a.param != param).collect();
    let mut header: Vec<String> = ["branch", "parent_branch", "start"].map(String::from).to_vec();
    header.extend(others.iter().map(|a| a.param.key().to_string()));
    header.push(param.key().to_string());
    for q in ["mean_x", "amp_x", "phase_x", "amp_y", "phase_y"] {
        header.extend((1..=n).map(|j| format!("{q}_{j}")));
    }
    header.extend(
        ["pattern", "floquet_max_abs", "floquet_kind", "stable", "point_type"].map(String::from),
    );
    let mut out = Vec::new();
    let mut id = 0;
    for (index, branches) in rows {
        let first = id;
        let point = grid.point(*index);
        let coords: Vec<String> = grid
            .axes
            .iter()
            .zip(&point.coords)
            .filter(|(a, _)| a.param != param)
            .map(|(a, &v)| axis_cell(a.param, v))
            .collect();
        for b in branches {
            for p in &b.points {
                let o = observables(&point.model, param, &grid.plan, p);
                let f = p.floquet();
                let parent = b.parent.map_or(String::new(), |k| (first + k).to_string());
                let mut r = vec![id.to_string(), parent, b.start.to_string()];
                r.extend(coords.iter().cloned());
                r.push(cell(p.param));
                for v in [&o.mean_x, &o.amp_x, &o.phase_x, &o.amp_y, &o.phase_y] {
                    r.extend((0..n).map(|j| v.get(j).map_or(String::new(), |&x| cell(x))));
                }
                r.push(crate::physics::classify::pattern(&o));
                r.push(cell(f.max_abs));
                // Multipliers that could not be computed (src/physics/eigen.rs): NaN and no kind or
                // stability, as a scan row shows them.
                let known = |s: String| if f.is_known() { s } else { String::new() };
                r.push(known(f.kind.name().to_string()));
                r.push(known(p.stable().to_string()));
                r.push(p.point_type.name().to_string());
                out.push(r);
            }
            id += 1;
        }
    }
    crate::output::Table { header, rows: out }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point whose multipliers could not be computed shows NaN and neither a kind nor a
    /// stability (not `real_positive` and `false`), the next point its own.
    #[test]
    fn unknown_multipliers_show_no_kind_and_no_stability() {
        let grid = Grid::from_toml("[model]\nn = 2\n[axes]\nlambda = [-0.5]\n").unwrap();
        let point = |multipliers: Vec<Complex<f64>>| OrbitPoint {
            param: -0.5,
            state: vec![0.0; 8],
            multipliers,
            real_tol: crate::physics::floquet::REAL_TOL,
            point_type: PointType::Regular,
        };
        let branch = Branch {
            start: "scan",
            parent: None,
            points: vec![
                point(vec![Complex::new(f64::NAN, f64::NAN); 8]),
                point(vec![Complex::new(-0.5, 0.0); 8]),
            ],
            end: String::new(),
            symmetry: Symmetry::default(),
        };
        let t = table(&grid, Param::Lambda, &[(0, vec![branch])]);
        let col = |name: &str| t.header.iter().position(|h| h == name).unwrap();
        let cells = |r: &Vec<String>| {
            ["floquet_max_abs", "floquet_kind", "stable"].map(|c| r[col(c)].clone())
        };
        assert_eq!(cells(&t.rows[0]), ["NaN", "", ""]);
        assert_eq!(cells(&t.rows[1]), ["0.5", "real_negative", "true"]);
    }
}
