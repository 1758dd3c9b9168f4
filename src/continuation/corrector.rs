//! The corrector and the march along one branch: Newton on the orbit condition with the
//! pseudo-arclength condition, tangents, step control, and the location of special points.
//!
//! The orbit condition is P(u; p) − u = 0, or on a branch with the spatio-temporal symmetry
//! u(t + T/2) = −σ u(t) (σ a permutation of the gyroscopes) the half-period condition
//! H(u; p) + σ u = 0, H the flow over the first half period: its solutions are the fixed points
//! of P with that symmetry, and the modes that break it (a buckled N = 3 ring's nearly neutral
//! orientation) are out of its kernel. The multipliers are those of the whole period either way:
//! M = (σ M_H)² on the symmetric branch.

use nalgebra::{Complex, DMatrix, DVector};

use super::batch::Batcher;
use super::{at, Branch, OrbitPoint, PointType, Row, Settings, Symmetry, LOCATE_TOL};
use crate::eigen::eigenvalues;
use crate::floquet::{flow, flow_map, REAL_TOL, REAL_TOL_F32};
use crate::grid::Param;
use crate::model::Physical;
use crate::plan::Plan;

/// The follower of one row: the base model, the parameter, the plan, the branch's symmetry.
pub(super) struct Follow<'a> {
    pub base: &'a Physical,
    pub param: Param,
    pub plan: &'a Plan,
    /// Pairs of gyroscopes held equal (the isotropy subspace of a switched branch): Newton
    /// steps and tangents are projected onto it, so that a nearly neutral mode out of it (the
    /// orientation of a buckled N = 3 ring) cannot carry the branch onto another pattern.
    pub equal: Vec<(usize, usize)>,
    /// σ of a branch followed by its half-period condition (gyroscope j goes to σ[j]).
    pub half: Option<Vec<usize>>,
    /// Where the Jacobians come from: None, f64 on this thread with the residual; a batcher,
    /// the backend's (f32 on a GPU) for all rows at once, the residual staying f64 here.
    pub jac: Option<&'a Batcher<'a>>,
}

/// A corrected point with what the next step needs.
pub(super) struct Solved {
    pub u: Vec<f64>,
    pub p: f64,
    /// The Jacobian of the orbit condition in u (M − I, or M_H + σ).
    pub j: DMatrix<f64>,
    /// The monodromy matrix over one period.
    pub m: DMatrix<f64>,
    /// The orbit condition's derivative in p.
    pub dp: DVector<f64>,
}

/// The orbit condition at one (u, p) as the fold locus takes it: residual, Jacobian in u,
/// derivative in p, monodromy.
pub(super) type Residual = (DVector<f64>, DMatrix<f64>, DVector<f64>, DMatrix<f64>);

/// The orbit condition at one (u, p): its residual, its Jacobians, the monodromy.
struct Eval {
    f: DVector<f64>,
    j: DMatrix<f64>,
    dp: DVector<f64>,
    m: DMatrix<f64>,
}

impl Follow<'_> {
    pub fn new<'a>(base: &'a Physical, param: Param, plan: &'a Plan) -> Follow<'a> {
        Follow { base, param, plan, equal: Vec::new(), half: None, jac: None }
    }

    /// The same follower with f64 Jacobians of its own (for locating special points).
    fn exact(&self) -> Follow<'_> {
        Follow {
            equal: self.equal.clone(),
            half: self.half.clone(),
            ..Follow::new(self.base, self.param, self.plan)
        }
    }

    /// Under what imaginary part (relative) a multiplier counts as real, and how far outside
    /// the circle one must be to count as outside: f64 Jacobians, or f32 ones from a GPU.
    fn margins(&self) -> (f64, f64) {
        match self.jac {
            None => (REAL_TOL, OUTSIDE),
            Some(_) => (REAL_TOL_F32, OUTSIDE_F32),
        }
    }

    /// Project the state part of `v` (its first 4N entries) orthogonally onto the subspace of
    /// `equal`: every class of gyroscopes the pairs join takes its mean.
    fn project(&self, v: &mut DVector<f64>) {
        let n = self.base.n;
        if self.equal.is_empty() {
            return;
        }
        // The class of each gyroscope: the smallest index it is joined to.
        let mut class: Vec<usize> = (0..n).collect();
        loop {
            let mut changed = false;
            for &(j, k) in &self.equal {
                let c = class[j].min(class[k]);
                if class[j] != c || class[k] != c {
                    (class[j], class[k], changed) = (c, c, true);
                }
            }
            if !changed {
                break;
            }
        }
        for a in 0..4 {
            let mut sum = vec![0.0; n];
            let mut count = vec![0usize; n];
            for j in 0..n {
                sum[class[j]] += v[a * n + j];
                count[class[j]] += 1;
            }
            for j in 0..n {
                v[a * n + j] = sum[class[j]] / count[class[j]] as f64;
            }
        }
    }

    /// The permutation matrix of σ on the state (every one of the four blocks).
    fn sigma(&self, sigma: &[usize]) -> DMatrix<f64> {
        let n = self.base.n;
        let mut s = DMatrix::zeros(4 * n, 4 * n);
        for a in 0..4 {
            for (j, &k) in sigma.iter().enumerate() {
                s[(a * n + j, a * n + k)] = 1.0;
            }
        }
        s
    }

    /// The orbit condition, its Jacobian in u and the monodromy at (u, p); ∂/∂p by a central
    /// difference of the flow.
    fn eval(&self, u: &[f64], p: f64) -> Option<Eval> {
        let period = self.plan.steps_per_period as u64;
        let steps = match self.half {
            Some(_) => 0..period / 2,
            None => 0..period,
        };
        let model = at(self.base, self.param, p);
        let (fu, mf) = match self.jac {
            None => flow_map(&model, self.plan, u, steps.clone()),
            Some(b) => {
                let fu = flow(&model, self.plan, u, steps.clone());
                (fu, b.jacobian(&model, u, steps.end as u32)?)
            }
        };
        let dim = u.len();
        let hp = 1e-6 * p.abs().max(1e-3);
        let plus = flow(&at(self.base, self.param, p + hp), self.plan, u, steps.clone());
        let minus = flow(&at(self.base, self.param, p - hp), self.plan, u, steps);
        let dp =
            DVector::from_iterator(dim, plus.iter().zip(&minus).map(|(a, b)| (a - b) / (2.0 * hp)));
        let fu = DVector::from_vec(fu);
        let u = DVector::from_column_slice(u);
        match &self.half {
            None => {
                let j = &mf - DMatrix::identity(dim, dim);
                Some(Eval { f: fu - u, j, dp, m: mf })
            }
            Some(sigma) => {
                let s = self.sigma(sigma);
                let f = fu + &s * u;
                let sm = &s * &mf;
                Some(Eval { f, j: mf + s, dp, m: &sm * &sm })
            }
        }
    }

    /// The orbit condition at (u, p) for the fold locus: residual, Jacobian in u, derivative in
    /// p, monodromy.
    pub(super) fn residual(&self, u: &[f64], p: f64) -> Option<Residual> {
        self.eval(u, p).map(|e| (e.f, e.j, e.dp, e.m))
    }

    /// [`Follow::project`] for the fold locus.
    pub(super) fn project_state(&self, v: &mut DVector<f64>) {
        self.project(v)
    }

    /// Newton at fixed p from `u`.
    pub fn polish(&self, u: &[f64], p: f64) -> Option<Solved> {
        let mut v = DVector::from_column_slice(u);
        self.project(&mut v);
        let mut u: Vec<f64> = v.iter().copied().collect();
        for _ in 0..30 {
            let e = self.eval(&u, p)?;
            let mut du = e.j.clone().lu().solve(&(-&e.f))?;
            self.project(&mut du);
            u.iter_mut().zip(du.iter()).for_each(|(a, d)| *a += d);
            if du.amax() < 1e-12 && e.f.amax() < 1e-9 {
                return Some(Solved { u, p, j: e.j, m: e.m, dp: e.dp });
            }
            if !du.amax().is_finite() || du.amax() > 1e3 {
                return None;
            }
        }
        None
    }

    /// The pseudo-arclength corrector from the predictor (û, p̂) along tangent `t`; with the
    /// number of Newton iterations it took.
    pub fn correct(&self, u0: &[f64], p0: f64, t: &DVector<f64>) -> Option<(Solved, usize)> {
        let dim = u0.len();
        let (mut u, mut p) = (u0.to_vec(), p0);
        // Start in the subspace, where the projected steps then keep every iterate.
        let mut v = DVector::from_iterator(dim + 1, u.iter().copied().chain([p]));
        self.project(&mut v);
        u.iter_mut().zip(v.iter()).for_each(|(a, b)| *a = *b);
        for it in 1..=12 {
            let e = self.eval(&u, p)?;
            // Converged on the residual (relative to the state, whose rounding floors it):
            // near a branch point the Jacobian is nearly singular and the step itself stays
            // at rounding noise.
            let scale = u.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            if e.f.amax() < 1e-10 * scale && it > 1 {
                return Some((Solved { u, p, j: e.j, m: e.m, dp: e.dp }, it - 1));
            }
            let mut a = DMatrix::zeros(dim + 1, dim + 1);
            a.view_mut((0, 0), (dim, dim)).copy_from(&e.j);
            a.view_mut((0, dim), (dim, 1)).copy_from(&e.dp);
            a.view_mut((dim, 0), (1, dim + 1)).copy_from(&t.transpose());
            let along: f64 =
                (0..dim).map(|i| t[i] * (u[i] - u0[i])).sum::<f64>() + t[dim] * (p - p0);
            let mut rhs = DVector::zeros(dim + 1);
            rhs.rows_mut(0, dim).copy_from(&(-&e.f));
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
                _ => outside(&multipliers(&s.m), self.margins()) == counts,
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
    pub fn tangent(&self, s: &Solved, prev: &DVector<f64>) -> Option<DVector<f64>> {
        let dim = s.u.len();
        let mut a = DMatrix::zeros(dim + 1, dim + 1);
        a.view_mut((0, 0), (dim, dim)).copy_from(&s.j);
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
/// The same for multipliers of an f32 monodromy matrix (GPU), good to about 1e-5.
const OUTSIDE_F32: f64 = 1.0 + 1e-4;

/// Multipliers outside the unit circle: (real above +1, real below −1, complex).
fn outside(mult: &[Complex<f64>], (real_tol, margin): (f64, f64)) -> (usize, usize, usize) {
    let mut c = (0, 0, 0);
    for z in mult.iter().filter(|z| z.norm() > margin) {
        if z.im.abs() > real_tol * z.norm() {
            c.2 += 1;
        } else if z.re > 0.0 {
            c.0 += 1;
        } else {
            c.1 += 1;
        }
    }
    c
}

/// How a multiplier went through the unit circle between two points, from `a` (the
/// multipliers of the first) to `b`: each of `b` is matched to the nearest of `a` not yet
/// matched, and one that is inside the circle by the margin at one end and outside by it at the
/// other crossed it: real positive where it crossed a branch point, real negative a period
/// doubling, complex (at both ends) a torus. Two complex multipliers that meet on the real axis
/// and part there cross nothing; nor does one that sits at 1 where a switched branch starts
/// (the second direction of a 2-D kernel, a buckled ring's orientation) and only leaves the
/// margin, however many others change meanwhile.
fn crossing(
    a: &[Complex<f64>],
    b: &[Complex<f64>],
    (real_tol, margin): (f64, f64),
) -> Option<PointType> {
    let mut used = vec![false; a.len()];
    let mut found = None;
    let mut order: Vec<usize> = (0..b.len()).collect();
    order.sort_by(|&i, &j| b[j].norm().total_cmp(&b[i].norm()));
    for i in order {
        let z = b[i];
        let k = (0..a.len())
            .filter(|&k| !used[k])
            .min_by(|&k, &l| (a[k] - z).norm().total_cmp(&(a[l] - z).norm()))?;
        used[k] = true;
        let w = a[k];
        let through = (w.norm() < 2.0 - margin && z.norm() > margin)
            || (w.norm() > margin && z.norm() < 2.0 - margin);
        if !through {
            continue;
        }
        let real = |c: Complex<f64>| c.im.abs() <= real_tol * c.norm();
        let kind = match (real(w), real(z)) {
            (false, false) => PointType::Ns,
            _ if (if real(z) { z.re } else { w.re }) > 0.0 => PointType::Bp,
            _ => PointType::Pd,
        };
        // A branch point before a torus or a period doubling in the same step.
        if found.is_none() || kind == PointType::Bp {
            found = Some(kind);
        }
    }
    found
}

/// The eigenvalues of `m`; NaN for each where they could not be computed (src/eigen.rs), which
/// `leading_of` reports as an unknown stability.
fn multipliers(m: &DMatrix<f64>) -> Vec<Complex<f64>> {
    eigenvalues(m).unwrap_or_else(|| vec![Complex::new(f64::NAN, f64::NAN); m.nrows()])
}

/// Follow the branch through `u0` (any state near an orbit) at p = `from` towards `to`.
pub fn follow(row: &Row, u0: &[f64], (from, to): (f64, f64), start: &'static str) -> Branch {
    let Row { base, param, plan, settings, jac } = *row;
    // Gyroscopes alike in the start (all of them on the synchronized orbit) are held alike:
    // where the branch meets a branch point with a 2-D kernel (N = 3, and N = 6 at N = 3's
    // λ_c) the corrector's system is nearly singular along the kernel, and its rounding would
    // otherwise throw the iterates off the branch's subspace.
    let equal = alike(u0, base.n, 1e-8);
    let f = Follow { equal, jac, ..Follow::new(base, param, plan) };
    let mut branch = Branch {
        start,
        parent: None,
        points: Vec::new(),
        end: String::new(),
        symmetry: Default::default(),
    };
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

/// Whether the branch turned in p between `cur` and `next` (their f32 tangents say it did):
/// with f64 Jacobians the answer stands; with f32 ones (GPU) the two tangents are taken again
/// from f64 ones, since next to a branch point the tangent's system is nearly singular and
/// f32 rounding can flip its p component.
fn turned_exactly(f: &Follow, cur: &Solved, next: &Solved, t: &DVector<f64>) -> bool {
    if f.jac.is_none() {
        return true;
    }
    let exact = f.exact();
    let again = |s: &Solved| {
        let e = exact.eval(&s.u, s.p)?;
        exact.tangent(&Solved { u: s.u.clone(), p: s.p, j: e.j, m: e.m, dp: e.dp }, t)
    };
    let dim = cur.u.len();
    match (again(cur), again(next)) {
        (Some(a), Some(b)) => a[dim].signum() != b[dim].signum(),
        _ => true,
    }
}

/// Push the regular point `s` onto `b`. Where its Jacobians were f32 (GPU) and a multiplier is
/// within their accuracy of the unit circle (next to a branch point, or the nearly neutral
/// orientation of a buckled N = 3 ring), its multipliers are taken again from f64 ones, so that
/// `stable` says what the CPU says.
fn push_judged(f: &Follow, b: &mut Branch, s: &Solved) {
    let (real_tol, margin) = f.margins();
    let near =
        |m: &DMatrix<f64>| multipliers(m).iter().any(|z| (z.norm() - 1.0).abs() < margin - 1.0);
    if f.jac.is_some() && near(&s.m) {
        let exact = f.exact();
        if let Some(e) = exact.eval(&s.u, s.p) {
            let s = Solved { u: s.u.clone(), p: s.p, j: e.j, m: e.m, dp: e.dp };
            return push(b, &s, PointType::Regular, exact.margins().0);
        }
    }
    push(b, s, PointType::Regular, real_tol)
}

/// The pairs of gyroscopes whose four coordinates in `u` agree within `tol` of its size.
pub(super) fn alike(u: &[f64], n: usize, tol: f64) -> Vec<(usize, usize)> {
    let size = u.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
    let mut pairs = Vec::new();
    for j in 0..n {
        for k in j + 1..n {
            if (0..4).all(|a| (u[a * n + j] - u[a * n + k]).abs() <= tol * size) {
                pairs.push((j, k));
            }
        }
    }
    pairs
}

/// Push `s` onto `b` as a point of kind `kind`, its multipliers counted real under `real_tol`.
fn push(b: &mut Branch, s: &Solved, kind: PointType, real_tol: f64) {
    b.points.push(OrbitPoint {
        param: s.p,
        state: s.u.clone(),
        multipliers: multipliers(&s.m),
        real_tol,
        point_type: kind,
    })
}

/// Continue from the corrected point `cur` along the unit tangent `t` until the range
/// `(lo, hi)` or a limit ends the branch.
pub(super) fn march(
    f: &Follow,
    mut cur: Solved,
    mut t: DVector<f64>,
    (lo, hi): (f64, f64),
    settings: Settings,
    mut branch: Branch,
) -> Branch {
    let param = f.param;
    let dim = cur.u.len();
    branch.symmetry = Symmetry { equal: f.equal.clone(), half: f.half.clone() };
    push_judged(f, &mut branch, &cur);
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
        let turned = t[dim].signum() != tn[dim].signum() && turned_exactly(f, &cur, &next, &t);
        // A special point between: located by bisection along the arc from `cur`.
        let special = match turned {
            true => Some(PointType::Lp),
            false => crossing(&ma, &mb, f.margins()),
        };
        if let Some(kind) = special {
            // Located with f64 Jacobians whatever gave the branch's (one row at a time).
            let exact = f.exact();
            let counts =
                exact.eval(&cur.u, cur.p).map(|e| outside(&multipliers(&e.m), exact.margins()));
            if let Some(s) = counts.and_then(|c| exact.locate(&cur, &t, ds, &kind, c)) {
                push(&mut branch, &s, kind, exact.margins().0);
            }
        }
        push_judged(f, &mut branch, &next);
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
