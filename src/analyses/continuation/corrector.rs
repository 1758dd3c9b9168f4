//! The corrector and the march along one branch: Newton on the orbit condition
//! ([`crate::engine::orbit::Condition`], full or half-period) with the pseudo-arclength condition,
//! tangents, step control, and the location of special points.

use nalgebra::{Complex, DMatrix, DVector};

use super::{Branch, OrbitPoint, PointType, Row, Settings, Symmetry, LOCATE_TOL};
use crate::engine::orbit::{alike, Condition, Solved};
use crate::physics::eigen::eigenvalues;
use crate::physics::floquet::{REAL_TOL, REAL_TOL_F32};

/// Under what imaginary part (relative) a multiplier counts as real, and how far outside the
/// circle one must be to count as outside: f64 Jacobians, or f32 ones from a GPU.
fn margins(f: &Condition) -> (f64, f64) {
    match f.jac {
        None => (REAL_TOL, OUTSIDE),
        Some(_) => (REAL_TOL_F32, OUTSIDE_F32),
    }
}

/// The pseudo-arclength corrector from the predictor (û, p̂) along tangent `t`; with the
/// number of Newton iterations it took.
pub(super) fn correct(
    f: &Condition,
    u0: &[f64],
    p0: f64,
    t: &DVector<f64>,
) -> Option<(Solved, usize)> {
    let dim = u0.len();
    let (mut u, mut p) = (u0.to_vec(), p0);
    // Start in the subspace, where the projected steps then keep every iterate.
    let mut v = DVector::from_iterator(dim + 1, u.iter().copied().chain([p]));
    f.project(&mut v);
    u.iter_mut().zip(v.iter()).for_each(|(a, b)| *a = *b);
    for it in 1..=12 {
        let e = f.eval(&u, p)?;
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
        let along: f64 = (0..dim).map(|i| t[i] * (u[i] - u0[i])).sum::<f64>() + t[dim] * (p - p0);
        let mut rhs = DVector::zeros(dim + 1);
        rhs.rows_mut(0, dim).copy_from(&(-&e.f));
        rhs[dim] = -along;
        let mut dx = a.lu().solve(&rhs)?;
        if !dx.amax().is_finite() {
            return None;
        }
        f.project(&mut dx);
        u.iter_mut().zip(dx.iter()).for_each(|(x, d)| *x += d);
        p += dx[dim];
    }
    None
}

/// The special point `kind` on the arc from `cur` along `t` within `ds`, by bisection: for
/// a fold on the sign of the tangent's p component, else on whether the multipliers outside
/// the unit circle are still counted as at `cur` (`counts`); to [`LOCATE_TOL`] in p.
fn locate(
    f: &Condition,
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
        let Some((s, _)) = correct(f, &pu, cur.p + x * t[dim], t) else {
            break;
        };
        let before = match kind {
            PointType::Lp => {
                tangent(f, &s, t).is_some_and(|tt| tt[dim].signum() == t[dim].signum())
            }
            _ => outside(&multipliers(&s.m), margins(f)) == counts,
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
pub(super) fn tangent(f: &Condition, s: &Solved, prev: &DVector<f64>) -> Option<DVector<f64>> {
    let dim = s.u.len();
    let mut a = DMatrix::zeros(dim + 1, dim + 1);
    a.view_mut((0, 0), (dim, dim)).copy_from(&s.j);
    a.view_mut((0, dim), (dim, 1)).copy_from(&s.dp);
    a.view_mut((dim, 0), (1, dim + 1)).copy_from(&prev.transpose());
    let mut e = DVector::zeros(dim + 1);
    e[dim] = 1.0;
    let mut t = a.lu().solve(&e)?;
    f.project(&mut t);
    let norm = t.norm();
    (norm.is_finite() && norm > 0.0).then(|| t / norm)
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

/// The eigenvalues of `m`; NaN for each where they could not be computed (src/physics/eigen.rs), which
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
    let f = Condition { equal, jac, ..Condition::new(base, param, plan) };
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
    let t = tangent(&f, &cur, &t).unwrap_or(t);
    march(&f, cur, t, (from.min(to), from.max(to)), settings, branch)
}

/// Whether the branch turned in p between `cur` and `next` (their f32 tangents say it did):
/// with f64 Jacobians the answer stands; with f32 ones (GPU) the two tangents are taken again
/// from f64 ones, since next to a branch point the tangent's system is nearly singular and
/// f32 rounding can flip its p component.
fn turned_exactly(f: &Condition, cur: &Solved, next: &Solved, t: &DVector<f64>) -> bool {
    if f.jac.is_none() {
        return true;
    }
    let exact = f.exact();
    let again = |s: &Solved| {
        let e = exact.eval(&s.u, s.p)?;
        tangent(&exact, &e.solved(&s.u, s.p), t)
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
fn push_judged(f: &Condition, b: &mut Branch, s: &Solved) {
    let (real_tol, margin) = margins(f);
    let near =
        |m: &DMatrix<f64>| multipliers(m).iter().any(|z| (z.norm() - 1.0).abs() < margin - 1.0);
    if f.jac.is_some() && near(&s.m) {
        let exact = f.exact();
        if let Some(e) = exact.eval(&s.u, s.p) {
            let s = e.solved(&s.u, s.p);
            return push(b, &s, PointType::Regular, margins(&exact).0);
        }
    }
    push(b, s, PointType::Regular, real_tol)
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
    f: &Condition,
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
        let Some((next, its)) = correct(f, &pred_u, pred_p, &t) else {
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
        let Some(tn) = tangent(f, &next, &t) else {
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
            false => crossing(&ma, &mb, margins(f)),
        };
        if let Some(kind) = special {
            // Located with f64 Jacobians whatever gave the branch's (one row at a time).
            let exact = f.exact();
            let counts =
                exact.eval(&cur.u, cur.p).map(|e| outside(&multipliers(&e.m), margins(&exact)));
            if let Some(s) = counts.and_then(|c| locate(&exact, &cur, &t, ds, &kind, c)) {
                push(&mut branch, &s, kind, margins(&exact).0);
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
