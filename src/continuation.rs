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

use crate::floquet::{period_map, Floquet, REAL_TOL};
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
    /// First and smallest arclength step, and the largest step in the parameter.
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
        crate::floquet::leading_of(self.multipliers.iter(), REAL_TOL)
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
    /// Pairs of gyroscopes held equal (the isotropy subspace of a switched branch): Newton
    /// steps and tangents are projected onto it, so that a nearly neutral mode out of it (the
    /// orientation of a buckled N = 3 ring) cannot carry the branch onto another pattern.
    equal: Vec<(usize, usize)>,
}

impl Follow<'_> {
    /// Project the state part of `v` (its first 4N entries) onto the subspace of `equal`.
    fn project(&self, v: &mut DVector<f64>) {
        let n = self.base.n;
        for &(j, k) in &self.equal {
            for a in 0..4 {
                let m = 0.5 * (v[a * n + j] + v[a * n + k]);
                v[a * n + j] = m;
                v[a * n + k] = m;
            }
        }
    }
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
        // Start in the subspace, where the projected steps then keep every iterate.
        let mut v = DVector::from_iterator(dim + 1, u.iter().copied().chain([p]));
        self.project(&mut v);
        u.iter_mut().zip(v.iter()).for_each(|(a, b)| *a = *b);
        for it in 1..=12 {
            let (f, j, dp) = self.eval(&u, p);
            // Converged on the residual (relative to the state, whose rounding floors it):
            // near a branch point the Jacobian is nearly singular and the step itself stays
            // at rounding noise.
            let scale = u.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            if f.amax() < 1e-10 * scale && it > 1 {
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
            let mut dx = a.lu().solve(&rhs)?;
            if !dx.amax().is_finite() {
                return None;
            }
            self.project(&mut dx);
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
            let Some((s, _)) = self.correct(&pu, cur.p + x * t[dim], t) else {
                break;
            };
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
        let mut t = a.lu().solve(&e)?;
        self.project(&mut t);
        let norm = t.norm();
        (norm.is_finite() && norm > 0.0).then(|| t / norm)
    }
}

/// How far outside the unit circle a multiplier must be to count as outside: a multiplier
/// within rounding of 1 (the nearly neutral orientation of a buckled N = 3 ring next to λ_c)
/// would otherwise flicker in and out.
const OUTSIDE: f64 = 1.0 + 1e-7;

/// Multipliers outside the unit circle: (real above +1, real below −1, complex).
fn outside(mult: &[Complex<f64>]) -> (usize, usize, usize) {
    let mut c = (0, 0, 0);
    for z in mult.iter().filter(|z| z.norm() > OUTSIDE) {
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
    let f = Follow { base, param, plan, equal: Vec::new() };
    let mut branch = Branch { start, parent: None, points: Vec::new(), end: String::new() };
    let Some(cur) = f.polish(u0, from) else {
        branch.end = format!("the start at {} = {from} did not converge to an orbit", param.key());
        return branch;
    };
    let dim = cur.u.len();
    let mut t = DVector::zeros(dim + 1);
    t[dim] = (to - from).signum();
    let t = f.tangent(&cur, &t).unwrap_or(t);
    march(&f, cur, t, (from.min(to), from.max(to)), settings, branch)
}

/// Push `s` onto `b` as a point of kind `kind`.
fn push(b: &mut Branch, s: &Solved, kind: PointType) {
    b.points.push(OrbitPoint {
        param: s.p,
        state: s.u.clone(),
        multipliers: multipliers(&s.m),
        point_type: kind,
    })
}

/// Switch at the branch point `bp` of a branch onto the branches it meets: one per isotropy
/// type of the kernel of M − I (for N = 3 the (a, a, b) and (0, +s, −s) patterns, for a 1-D
/// kernel its vector), each followed within `range` from a first step of `ds` along it.
pub fn switch(
    base: &Physical,
    param: Param,
    plan: &Plan,
    bp: &OrbitPoint,
    range: (f64, f64),
    settings: Settings,
    parent: usize,
) -> Vec<Branch> {
    let f = Follow { base, param, plan, equal: Vec::new() };
    let n = base.n;
    let dim = 4 * n;
    let (_, m) = period_map(&at(base, param, bp.param), plan, &bp.state);
    let svd = (m - DMatrix::identity(dim, dim)).svd(true, true);
    let Some(vt) = svd.v_t else { return Vec::new() };
    let smax = svd.singular_values.max();
    let kernel: Vec<DVector<f64>> = (0..dim)
        .filter(|&i| svd.singular_values[i] < 1e-4 * smax)
        .map(|i| vt.row(i).transpose())
        .collect();
    // Each direction with the pairs of gyroscopes its branch holds equal.
    type Direction = (DVector<f64>, Vec<(usize, usize)>);
    let mut directions: Vec<Direction> = kernel.iter().map(|v| (v.clone(), Vec::new())).collect();
    if n == 3 && kernel.len() == 2 {
        // The kernel is φ ⊗ c with Σ c = 0: the mode φ of one gyroscope from a kernel vector,
        // then the profiles (1, −½, −½) and (0, 1, −1).
        let k = &kernel[0];
        let j = (0..n).max_by(|&a, &b| {
            let norm = |j: usize| (0..4).map(|c| k[c * n + j].powi(2)).sum::<f64>();
            norm(a).total_cmp(&norm(b))
        });
        let j = j.expect("a gyroscope");
        // (a, b, b) moves gyroscopes 2 and 3 alike. The (0, +s, −s) saddle has no such
        // subspace of P (its symmetry is spatio-temporal, u(t + T/2) = −σ₂₃ u(t)), and along
        // its nearly neutral orientation mode the corrector slides onto (a, b, b) turned:
        // not followed until that symmetry is held.
        directions = [([1.0, -0.5, -0.5], Vec::new())]
            .into_iter()
            .map(|(w, equal)| {
                let v = DVector::from_fn(dim, |i, _| k[(i / n) * n + j] * w[i % n]);
                let norm = v.norm();
                (v / norm, equal)
            })
            .collect();
    }
    // Every pair of gyroscopes that a direction moves alike is held equal along its branch.
    for (v, equal) in &mut directions {
        for j in 0..n {
            for k in j + 1..n {
                let d: f64 = (0..4).map(|a| (v[a * n + j] - v[a * n + k]).powi(2)).sum();
                if d.sqrt() < 1e-6 * v.norm() && !equal.contains(&(j, k)) {
                    equal.push((j, k));
                }
            }
        }
    }
    let scale = bp.state.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-3);
    directions
        .into_iter()
        .map(|(v, equal)| {
            let f = Follow { base: f.base, param: f.param, plan: f.plan, equal };
            let mut branch = Branch {
                start: "BP",
                parent: Some(parent),
                points: Vec::new(),
                end: String::new(),
            };
            let mut t = DVector::zeros(dim + 1);
            t.rows_mut(0, dim).copy_from(&v);
            // A first step off the branch point along v, corrected on the plane across it.
            let mut h = 1e-2 * scale;
            let first = loop {
                let u: Vec<f64> = (0..dim).map(|i| bp.state[i] + h * v[i]).collect();
                if let Some((s, _)) = f.correct(&u, bp.param, &t) {
                    break Some(s);
                }
                h *= 0.5;
                if h < 1e-6 * scale {
                    break None;
                }
            };
            let Some(first) = first else {
                branch.end =
                    format!("no branch found off the BP at {} = {}", param.key(), bp.param);
                return branch;
            };
            let Some(t) = f.tangent(&first, &t) else {
                branch.end =
                    format!("a singular tangent off the BP at {} = {}", param.key(), bp.param);
                return branch;
            };
            march(&f, first, t, range, settings, branch)
        })
        .collect()
}

/// Continue from the corrected point `cur` along the unit tangent `t` until the range
/// `(lo, hi)` or a limit ends the branch.
fn march(
    f: &Follow,
    mut cur: Solved,
    mut t: DVector<f64>,
    (lo, hi): (f64, f64),
    settings: Settings,
    mut branch: Branch,
) -> Branch {
    let param = f.param;
    let dim = cur.u.len();
    push(&mut branch, &cur, PointType::Regular);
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
        // A step over which the tangent turned by more than ~18° may have jumped to another
        // branch (past a fold): take it again, shorter.
        if t.dot(&tn) < 0.95 && ds > 4.0 * settings.ds_min {
            ds *= 0.5;
            continue;
        }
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
        // Grow after quick corrections, up to a step of `ds_max` in p (the state may change
        // much faster than p along a branch, as a pitchfork's buckling does).
        // ... and of a twentieth of the state's size in the state.
        let size = next.u.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let t_u = tn.rows(0, dim).norm().max(1e-12);
        let cap = (settings.ds_max / tn[dim].abs().max(1e-12)).min(0.05 * size / t_u);
        ds = match its {
            0..=3 => (ds * 1.5).min(cap),
            4..=5 => ds.min(cap),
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
    // One level of branch switching: the branches met at each BP of those followed so far.
    let range = (from.min(to), from.max(to));
    let mut switched = Vec::new();
    for (k, b) in out.iter().enumerate() {
        for p in b.points.iter().filter(|p| p.point_type == PointType::Bp) {
            switched.extend(switch(&base, param, plan, p, range, settings, k));
        }
    }
    out.extend(switched);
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
