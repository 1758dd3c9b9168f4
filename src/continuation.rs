//! Continuation of the ring's periodic orbits (`gyroscan continue`): branches of fixed points of
//! the stroboscopic map P (one drive period of the scan's own RK4, so a branch point found here
//! is the one the scan's classes show), followed in a model parameter by pseudo-arclength, with
//! the stability of every point and its special points located.
//!
//! A point is x = (u, p): the state u at a period start and the parameter p. The corrector is
//! Newton on P(u; p) − u = 0 with the arclength condition t · (x − x̂) = 0 (x̂ the predictor
//! x + ds t), its Jacobian [M − I, ∂P/∂p; tᵀ] from the monodromy matrix M (the variational
//! equations, [`crate::floquet::period_map`]) and a central difference for ∂P/∂p. The step grows
//! after quick corrections and halves after failed ones. Between two points the multipliers
//! outside the unit circle are counted (real above +1, real below −1, complex): a change of the
//! first is a branch point `BP` (a fold `LP` where the tangent's p component changes sign
//! instead), of the second a period doubling `PD`, of the third a torus `NS`; each is located by
//! bisection along the arc to [`LOCATE_TOL`] in p.

use nalgebra::{Complex, DMatrix, DVector};

use crate::floquet::{period_map, Floquet, Kind, REAL_TOL};
use crate::grid::{Grid, Param};
use crate::integrate::integrate;
use crate::model::{DriveTable, Physical, Rk4};
use crate::observables::Observables;
use crate::plan::{initial_state, step, Plan, Transient};

/// How far in p a special point is located.
pub const LOCATE_TOL: f64 = 1e-9;

/// Limits of one branch.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub max_points: usize,
    /// First, smallest and largest arclength step.
    pub ds: f64,
    pub ds_min: f64,
    pub ds_max: f64,
}

impl Settings {
    /// Steps for a parameter range of width `width`.
    pub fn for_range(width: f64, max_points: usize) -> Settings {
        Settings { max_points, ds: width / 200.0, ds_min: width * 1e-9, ds_max: width / 40.0 }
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
    pub point_type: PointType,
}

impl OrbitPoint {
    pub fn floquet(&self) -> Floquet {
        let best = self.multipliers.iter().max_by(|a, b| a.norm().total_cmp(&b.norm()));
        let z = best.copied().unwrap_or_default();
        let kind = if z.im.abs() > REAL_TOL * z.norm() {
            Kind::Complex
        } else if z.re >= 0.0 {
            Kind::RealPositive
        } else {
            Kind::RealNegative
        };
        Floquet { max_abs: z.norm(), kind, leading: (z.re, z.im) }
    }

    pub fn stable(&self) -> bool {
        self.multipliers.iter().all(|z| z.norm() < 1.0)
    }
}

/// A followed branch: where it started, its points, why it ended.
#[derive(Clone, Debug)]
pub struct Branch {
    /// `scan` (the orbit a scan settles on at the range's first value) or `synchronized` (the
    /// exactly symmetric one).
    pub start: &'static str,
    pub points: Vec<OrbitPoint>,
    pub end: String,
}

/// The model of `base` at `param` = `v`.
fn at(base: &Physical, param: Param, v: f64) -> Physical {
    let mut m = base.clone();
    param.set(&mut m, v);
    m
}

/// P(u) alone: one drive period of RK4 from `u`.
fn map(model: &Physical, plan: &Plan, u: &[f64]) -> Vec<f64> {
    let ring = model.ring::<f64>();
    let p = plan.steps_per_period as u64;
    let h = step(&ring, plan);
    let drive = DriveTable::<f64>::new(p as usize);
    let mut rk4 = Rk4::new(4 * model.n);
    let mut s = u.to_vec();
    for k in 0..p {
        rk4.step(&ring, &mut s, h, drive.at_step(k), [&[], &[], &[]]);
    }
    s
}

/// The follower of one row: the base model, the parameter, the plan.
struct Follow<'a> {
    base: &'a Physical,
    param: Param,
    plan: &'a Plan,
}

/// A corrected point with what the next step needs.
struct Solved {
    u: Vec<f64>,
    p: f64,
    m: DMatrix<f64>,
    dp: DVector<f64>,
}

impl Follow<'_> {
    /// P(u) − u, M − I and ∂P/∂p at (u, p).
    fn eval(&self, u: &[f64], p: f64) -> (DVector<f64>, DMatrix<f64>, DVector<f64>) {
        let (pu, m) = period_map(&at(self.base, self.param, p), self.plan, u);
        let dim = u.len();
        let f = DVector::from_iterator(dim, pu.iter().zip(u).map(|(a, b)| a - b));
        let hp = 1e-6 * p.abs().max(1e-3);
        let plus = map(&at(self.base, self.param, p + hp), self.plan, u);
        let minus = map(&at(self.base, self.param, p - hp), self.plan, u);
        let dp =
            DVector::from_iterator(dim, plus.iter().zip(&minus).map(|(a, b)| (a - b) / (2.0 * hp)));
        (f, m - DMatrix::identity(dim, dim), dp)
    }

    /// Newton at fixed p from `u`.
    fn polish(&self, u: &[f64], p: f64) -> Option<Solved> {
        let mut u = u.to_vec();
        for _ in 0..30 {
            let (f, j, dp) = self.eval(&u, p);
            let du = j.clone().lu().solve(&(-&f))?;
            u.iter_mut().zip(du.iter()).for_each(|(a, d)| *a += d);
            if du.amax() < 1e-12 && f.amax() < 1e-9 {
                let m = j + DMatrix::identity(u.len(), u.len());
                return Some(Solved { u, p, m, dp });
            }
            if !du.amax().is_finite() || du.amax() > 1e3 {
                return None;
            }
        }
        None
    }

    /// The pseudo-arclength corrector from the predictor (û, p̂) along tangent `t`; with the
    /// number of Newton iterations it took.
    fn correct(&self, u0: &[f64], p0: f64, t: &DVector<f64>) -> Option<(Solved, usize)> {
        let dim = u0.len();
        let (mut u, mut p) = (u0.to_vec(), p0);
        for it in 1..=12 {
            let (f, j, dp) = self.eval(&u, p);
            // Converged on the residual: near a branch point the Jacobian is nearly singular
            // and the step itself stays at rounding noise.
            if f.amax() < 1e-11 && it > 1 {
                let m = j + DMatrix::identity(dim, dim);
                return Some((Solved { u, p, m, dp }, it - 1));
            }
            let mut a = DMatrix::zeros(dim + 1, dim + 1);
            a.view_mut((0, 0), (dim, dim)).copy_from(&j);
            a.view_mut((0, dim), (dim, 1)).copy_from(&dp);
            a.view_mut((dim, 0), (1, dim + 1)).copy_from(&t.transpose());
            let along: f64 =
                (0..dim).map(|i| t[i] * (u[i] - u0[i])).sum::<f64>() + t[dim] * (p - p0);
            let mut rhs = DVector::zeros(dim + 1);
            rhs.rows_mut(0, dim).copy_from(&(-&f));
            rhs[dim] = -along;
            let dx = a.lu().solve(&rhs)?;
            if !dx.amax().is_finite() {
                return None;
            }
            u.iter_mut().zip(dx.iter()).for_each(|(x, d)| *x += d);
            p += dx[dim];
        }
        None
    }

    /// The special point `kind` on the arc from `cur` along `t` within `ds`, by bisection: for
    /// a fold on the sign of the tangent's p component, else on whether the multipliers outside
    /// the unit circle are still counted as at `cur` (`counts`); to [`LOCATE_TOL`] in p.
    fn locate(
        &self,
        cur: &Solved,
        t: &DVector<f64>,
        ds: f64,
        kind: &PointType,
        counts: (usize, usize, usize),
    ) -> Option<Solved> {
        let dim = cur.u.len();
        let (mut a, mut b) = (0.0, ds);
        let mut found = None;
        while (b - a) * t[dim].abs().max(1e-3) > LOCATE_TOL {
            let x = 0.5 * (a + b);
            let pu: Vec<f64> = (0..dim).map(|i| cur.u[i] + x * t[i]).collect();
            let Some((s, _)) = self.correct(&pu, cur.p + x * t[dim], t) else { break };
            let before = match kind {
                PointType::Lp => {
                    self.tangent(&s, t).is_some_and(|tt| tt[dim].signum() == t[dim].signum())
                }
                _ => outside(&multipliers(&s.m)) == counts,
            };
            if before {
                a = x;
            } else {
                b = x;
            }
            found = Some(s);
        }
        found
    }

    /// The unit tangent at `s` oriented along `prev`.
    fn tangent(&self, s: &Solved, prev: &DVector<f64>) -> Option<DVector<f64>> {
        let dim = s.u.len();
        let mut a = DMatrix::zeros(dim + 1, dim + 1);
        a.view_mut((0, 0), (dim, dim)).copy_from(&(&s.m - DMatrix::identity(dim, dim)));
        a.view_mut((0, dim), (dim, 1)).copy_from(&s.dp);
        a.view_mut((dim, 0), (1, dim + 1)).copy_from(&prev.transpose());
        let mut e = DVector::zeros(dim + 1);
        e[dim] = 1.0;
        let t = a.lu().solve(&e)?;
        let norm = t.norm();
        (norm.is_finite() && norm > 0.0).then(|| t / norm)
    }
}

/// Multipliers outside the unit circle: (real above +1, real below −1, complex).
fn outside(mult: &[Complex<f64>]) -> (usize, usize, usize) {
    let mut c = (0, 0, 0);
    for z in mult.iter().filter(|z| z.norm() > 1.0) {
        if z.im.abs() > REAL_TOL * z.norm() {
            c.2 += 1;
        } else if z.re > 0.0 {
            c.0 += 1;
        } else {
            c.1 += 1;
        }
    }
    c
}

fn multipliers(m: &DMatrix<f64>) -> Vec<Complex<f64>> {
    m.complex_eigenvalues().iter().copied().collect()
}

/// Follow the branch through `u0` (any state near an orbit) at p = `from` towards `to`.
pub fn follow(
    base: &Physical,
    param: Param,
    plan: &Plan,
    u0: &[f64],
    (from, to): (f64, f64),
    settings: Settings,
    start: &'static str,
) -> Branch {
    let f = Follow { base, param, plan };
    let mut branch = Branch { start, points: Vec::new(), end: String::new() };
    let Some(mut cur) = f.polish(u0, from) else {
        branch.end = format!("the start at {} = {from} did not converge to an orbit", param.key());
        return branch;
    };
    let dim = cur.u.len();
    let mut t = DVector::zeros(dim + 1);
    t[dim] = (to - from).signum();
    t = f.tangent(&cur, &t).unwrap_or(t);
    let push = |b: &mut Branch, s: &Solved, kind: PointType| {
        b.points.push(OrbitPoint {
            param: s.p,
            state: s.u.clone(),
            multipliers: multipliers(&s.m),
            point_type: kind,
        })
    };
    push(&mut branch, &cur, PointType::Regular);
    let (lo, hi) = (from.min(to), from.max(to));
    let mut ds = settings.ds;
    loop {
        if branch.points.len() >= settings.max_points {
            branch.end = format!("the limit of {} points per branch", settings.max_points);
            break;
        }
        let pred_u: Vec<f64> = (0..dim).map(|i| cur.u[i] + ds * t[i]).collect();
        let pred_p = cur.p + ds * t[dim];
        let Some((next, its)) = f.correct(&pred_u, pred_p, &t) else {
            ds *= 0.5;
            if ds < settings.ds_min {
                branch.end =
                    format!("no convergence at {} = {} (a degenerate point?)", param.key(), cur.p);
                break;
            }
            continue;
        };
        if !(lo..=hi).contains(&next.p) {
            branch.end = format!("the end of the {} range", param.key());
            break;
        }
        let Some(tn) = f.tangent(&next, &t) else {
            branch.end = format!("a singular tangent at {} = {}", param.key(), next.p);
            break;
        };
        let (ma, mb) = (multipliers(&cur.m), multipliers(&next.m));
        let (ca, cb) = (outside(&ma), outside(&mb));
        let turned = t[dim].signum() != tn[dim].signum();
        // A special point between: located by bisection along the arc from `cur`.
        let special = if turned {
            Some(PointType::Lp)
        } else if ca.0 != cb.0 {
            Some(PointType::Bp)
        } else if ca.1 != cb.1 {
            Some(PointType::Pd)
        } else if ca.2 != cb.2 {
            Some(PointType::Ns)
        } else {
            None
        };
        if let Some(kind) = special {
            if let Some(s) = f.locate(&cur, &t, ds, &kind, ca) {
                push(&mut branch, &s, kind);
            }
        }
        push(&mut branch, &next, PointType::Regular);
        ds = match its {
            0..=3 => (ds * 1.5).min(settings.ds_max),
            4..=5 => ds,
            _ => ds * 0.5,
        };
        cur = next;
        t = tn;
    }
    if let Some(last) = branch.points.last_mut() {
        last.point_type = PointType::End(branch.end.clone());
    }
    branch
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
    let axis = grid.axes.iter().find(|a| a.param == param).expect("the continued axis");
    let (from, to) = (axis.from, axis.to);
    let base = at(&grid.point(index).model, param, from);
    let plan = &grid.plan;
    let scan = integrate::<f64>(&base, plan, &initial_state(&base, plan, grid.initial.as_ref()));
    let mut out = Vec::new();
    if !scan.final_state.is_empty() {
        out.push(follow(&base, param, plan, &scan.final_state, (from, to), settings, "scan"));
    }
    let sync = crate::boundary::synchronized_orbit(&base, plan);
    let same = out
        .first()
        .and_then(|b: &Branch| b.points.first())
        .is_some_and(|p| p.state.iter().zip(&sync).all(|(a, b)| (a - b).abs() < 1e-6));
    if !same && !sync.is_empty() {
        out.push(follow(&base, param, plan, &sync, (from, to), settings, "synchronized"));
    }
    out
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
                let mut r = vec![id.to_string(), String::new(), b.start.to_string()];
                r.extend(coords.iter().cloned());
                r.push(cell(p.param));
                for v in [&o.mean_x, &o.amp_x, &o.phase_x, &o.amp_y, &o.phase_y] {
                    r.extend((0..n).map(|j| v.get(j).map_or(String::new(), |&x| cell(x))));
                }
                r.push(crate::classify::pattern(&o));
                r.push(cell(f.max_abs));
                r.push(f.kind.name().to_string());
                r.push(p.stable().to_string());
                r.push(p.point_type.name().to_string());
                out.push(r);
            }
            id += 1;
        }
    }
    crate::output::Table { header, rows: out }
}
