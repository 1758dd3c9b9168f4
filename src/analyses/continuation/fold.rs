//! Two-parameter continuation of a fold (`continue --locus` at an `LP`): the curve in
//! (PARAM, PARAM2) along which a branch turns, such as the two jump frequencies of a stiffening
//! resonance over the drive amplitude, up to the cusp where they meet.
//!
//! At a fold the orbit is no function of (p, q) (two orbits merge there), so the curve is
//! followed in (u, p, q) on the augmented system F(u; p, q) = 0 (the orbit condition of the
//! branch, in its symmetry), σ(u; p, q) = μ*(u; p, q) − 1 = 0 (μ* the real multiplier nearest
//! +1, which is 1 at the fold), with pseudo-arclength in (u, p / wp, q / wq) (wp, wq the axes'
//! widths): Newton on [M − I, ∂F/∂p, ∂F/∂q; ∇σ; tᵀ], ∂F/∂q and ∇σ by central differences (4N
//! + 2 monodromy matrices for ∇σ: cheap for small rings, the price of a fold curve for large).

use nalgebra::{DMatrix, DVector};

use super::locus::{nearest_one, Locus, LocusPoint};
use super::{Branch, OrbitPoint};
use crate::engine::orbit::{at, Condition};
use crate::grid::Param;
use crate::physics::floquet::flow;
use crate::physics::model::Physical;
use crate::physics::plan::Plan;

/// The augmented system of one row.
struct Fold<'a> {
    base: &'a Physical,
    params: (Param, Param),
    plan: &'a Plan,
    branch: &'a Branch,
    widths: (f64, f64),
    /// An orthonormal basis of the branch's subspace of equal gyroscopes, as columns.
    basis: DMatrix<f64>,
}

/// A point of the fold curve: the state, p, q (unscaled).
type X = (Vec<f64>, f64, f64);

impl Fold<'_> {
    fn follower<'m>(&'m self, model: &'m Physical) -> Condition<'m> {
        Condition {
            equal: self.branch.symmetry.equal.clone(),
            half: self.branch.symmetry.half.clone(),
            ..Condition::new(model, self.params.0, self.plan)
        }
    }

    /// σ at (u, p, q).
    fn sigma(&self, u: &[f64], p: f64, q: f64) -> Option<f64> {
        let model = at(self.base, self.params.1, q);
        let (_, _, _, m) = self.follower(&model).residual(u, p)?;
        self.sigma_of(&m)
    }

    /// σ of the monodromy `m`: from its multipliers on the branch's subspace of equal
    /// gyroscopes (the map of an orthonormal basis Q of it, Qᵀ M Q), where the fold is; a
    /// symmetry-breaking multiplier that comes near 1 there (a branch point on the branch) is
    /// another one, which the fold curve is not to jump onto.
    fn sigma_of(&self, m: &DMatrix<f64>) -> Option<f64> {
        let q = &self.basis;
        let restricted = q.transpose() * m * q;
        Some(nearest_one(&restricted)? - 1.0)
    }

    /// The Jacobian rows [M − I, ∂F/∂P, ∂F/∂Q; ∇σ] (P = p / wp, Q = q / wq) and the residual
    /// (F, σ) at `x`.
    fn system(&self, x: &X) -> Option<(DMatrix<f64>, DVector<f64>)> {
        let (u, p, q) = (&x.0, x.1, x.2);
        let (wp, wq) = self.widths;
        let dim = u.len();
        let model = at(self.base, self.params.1, q);
        let f = self.follower(&model);
        let (res, j, dp, m) = f.residual(u, p)?;
        // ∂F/∂q by a central difference of the flow.
        let steps = match self.branch.symmetry.half {
            Some(_) => 0..self.plan.steps_per_period as u64 / 2,
            None => 0..self.plan.steps_per_period as u64,
        };
        let hq = 1e-6 * wq;
        let flow_at = |q: f64| {
            let m = at(&at(self.base, self.params.1, q), self.params.0, p);
            flow(&m, self.plan, u, steps.clone())
        };
        let (plus, minus) = (flow_at(q + hq), flow_at(q - hq));
        let dq =
            DVector::from_iterator(dim, plus.iter().zip(&minus).map(|(a, b)| (a - b) / (2.0 * hq)));
        let sigma = self.sigma_of(&m)?;
        let mut a = DMatrix::zeros(dim + 1, dim + 2);
        a.view_mut((0, 0), (dim, dim)).copy_from(&j);
        a.view_mut((0, dim), (dim, 1)).copy_from(&(dp * wp));
        a.view_mut((0, dim + 1), (dim, 1)).copy_from(&(dq * wq));
        // ∇σ projected onto the branch's subspace (the Newton steps are): its i-th entry is the
        // derivative along the projected unit vector P e_i, the same for every gyroscope of a
        // class of equal ones, so taken once per class.
        let hu = 1e-6 * u.iter().fold(1e-3f64, |s, v| s.max(v.abs()));
        let mut done: Vec<(DVector<f64>, f64)> = Vec::new();
        for i in 0..dim {
            let mut e = DVector::zeros(dim);
            e[i] = 1.0;
            f.project(&mut e);
            if let Some((_, d)) = done.iter().find(|(v, _)| *v == e) {
                a[(dim, i)] = *d;
                continue;
            }
            let shifted = |sign: f64| -> Vec<f64> {
                u.iter().zip(e.iter()).map(|(a, d)| a + sign * hu * d).collect()
            };
            let d = self.sigma(&shifted(1.0), p, q)? - self.sigma(&shifted(-1.0), p, q)?;
            a[(dim, i)] = d / (2.0 * hu);
            done.push((e, a[(dim, i)]));
        }
        let hp = 1e-6;
        a[(dim, dim)] =
            (self.sigma(u, p + hp * wp, q)? - self.sigma(u, p - hp * wp, q)?) / (2.0 * hp);
        a[(dim, dim + 1)] =
            (self.sigma(u, p, q + hp * wq)? - self.sigma(u, p, q - hp * wq)?) / (2.0 * hp);
        let mut r = DVector::zeros(dim + 1);
        r.rows_mut(0, dim).copy_from(&res);
        r[dim] = sigma;
        Some((a, r))
    }

    /// Newton on the augmented system with the plane t · (X − X̂) = 0 through the predictor X̂
    /// (scaled coordinates); the corrected point and its system.
    fn correct(&self, x0: &X, t: &DVector<f64>) -> Option<(X, DMatrix<f64>, f64)> {
        let (wp, wq) = self.widths;
        let dim = x0.0.len();
        let mut x = x0.clone();
        for it in 0..12 {
            let (a, r) = self.system(&x)?;
            let scale = x.0.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            if it > 0 && r.rows(0, dim).amax() < 1e-10 * scale && r[dim].abs() < 1e-9 {
                return Some((x, a, 1.0 + r[dim]));
            }
            let mut big = DMatrix::zeros(dim + 2, dim + 2);
            big.view_mut((0, 0), (dim + 1, dim + 2)).copy_from(&a);
            big.view_mut((dim + 1, 0), (1, dim + 2)).copy_from(&t.transpose());
            let along: f64 = (0..dim).map(|i| t[i] * (x.0[i] - x0.0[i])).sum::<f64>()
                + t[dim] * (x.1 - x0.1) / wp
                + t[dim + 1] * (x.2 - x0.2) / wq;
            let mut rhs = DVector::zeros(dim + 2);
            rhs.rows_mut(0, dim + 1).copy_from(&(-&r));
            rhs[dim + 1] = -along;
            let mut dx = big.lu().solve(&rhs)?;
            if !dx.amax().is_finite() {
                return None;
            }
            let model = at(self.base, self.params.1, x.2);
            self.follower(&model).project(&mut dx);
            x.0.iter_mut().zip(dx.iter()).for_each(|(v, d)| *v += d);
            x.1 += dx[dim] * wp;
            x.2 += dx[dim + 1] * wq;
        }
        None
    }

    /// The unit tangent of the curve at a point with system rows `a`, oriented along `prev`.
    fn tangent(&self, a: &DMatrix<f64>, prev: &DVector<f64>) -> Option<DVector<f64>> {
        let n = a.ncols();
        let mut big = DMatrix::zeros(n, n);
        big.view_mut((0, 0), (n - 1, n)).copy_from(a);
        big.view_mut((n - 1, 0), (1, n)).copy_from(&prev.transpose());
        let mut e = DVector::zeros(n);
        e[n - 1] = 1.0;
        let t = big.lu().solve(&e)?;
        let norm = t.norm();
        (norm.is_finite() && norm > 0.0).then(|| t / norm)
    }
}

/// Follow the fold `lp` of `branch` (branch `k` of its row) in (`params.0`, `params.1`) from
/// q = `ranges.1.0` towards `ranges.1.1`, within both ranges.
pub fn follow_fold(
    base: &Physical,
    plan: &Plan,
    params: (Param, Param),
    (k, branch): (usize, &Branch),
    lp: &OrbitPoint,
    ranges: ((f64, f64), (f64, f64)),
    max_points: usize,
) -> Locus {
    let ((p_from, p_to), (q_from, q_to)) = ranges;
    let widths = ((p_to - p_from).abs(), (q_to - q_from).abs());
    let dim = lp.state.len();
    let basis = {
        let f = Condition {
            equal: branch.symmetry.equal.clone(),
            ..Condition::new(base, params.0, plan)
        };
        let mut columns: Vec<DVector<f64>> = Vec::new();
        for i in 0..dim {
            let mut e = DVector::zeros(dim);
            e[i] = 1.0;
            f.project(&mut e);
            let e = &e / e.norm();
            if !columns.iter().any(|c| (c - &e).amax() < 1e-12) {
                columns.push(e);
            }
        }
        DMatrix::from_columns(&columns)
    };
    let fold = Fold { base, params, plan, branch, widths, basis };
    let mut locus = Locus { branch: k, kind: "LP", points: Vec::new(), end: String::new() };
    let (pk, qk) = (params.0.key(), params.1.key());
    let no = |p: f64, q: f64| format!("no convergence at {pk} = {p}, {qk} = {q}");
    let inside = |p: f64, q: f64| {
        (p_from.min(p_to)..=p_from.max(p_to)).contains(&p)
            && (q_from.min(q_to)..=q_from.max(q_to)).contains(&q)
    };
    // The fold itself, corrected at fixed q (it was located on the branch to 1e-9 in p).
    let mut fixed_q = DVector::zeros(dim + 2);
    fixed_q[dim + 1] = 1.0;
    let start: X = (lp.state.clone(), lp.param, q_from);
    let Some((mut x, a, mu)) = fold.correct(&start, &fixed_q) else {
        locus.end = no(lp.param, q_from);
        return locus;
    };
    locus.points.push(LocusPoint { p: x.1, q: x.2, multiplier: mu });
    let mut toward = DVector::zeros(dim + 2);
    toward[dim + 1] = (q_to - q_from).signum();
    let Some(mut t) = fold.tangent(&a, &toward) else {
        locus.end = no(x.1, x.2);
        return locus;
    };
    let (mut ds, ds_min, ds_max) = (0.02, 1e-6, 0.05);
    loop {
        if locus.points.len() >= max_points {
            locus.end = format!("the limit of {max_points} points per curve");
            break;
        }
        let pred: X = (
            x.0.iter().zip(t.iter()).map(|(v, d)| v + ds * d).collect(),
            x.1 + ds * t[dim] * widths.0,
            x.2 + ds * t[dim + 1] * widths.1,
        );
        let Some((nx, na, mu)) = fold.correct(&pred, &t) else {
            ds *= 0.5;
            if ds < ds_min {
                locus.end = no(x.1, x.2);
                break;
            }
            continue;
        };
        if !inside(nx.1, nx.2) {
            let q_out = !(q_from.min(q_to)..=q_from.max(q_to)).contains(&nx.2);
            locus.end = match q_out {
                true => format!("the end of the {qk} range"),
                false => format!("the end of the {pk} range"),
            };
            // The curve's last point on the range's edge in q, where it crosses it there.
            let edge = if nx.2 > q_from.max(q_to) { q_from.max(q_to) } else { q_from.min(q_to) };
            let w = (edge - x.2) / (nx.2 - x.2);
            let between: X = (
                x.0.iter().zip(&nx.0).map(|(a, b)| a + w * (b - a)).collect(),
                x.1 + w * (nx.1 - x.1),
                edge,
            );
            if let Some((e, _, mu)) = fold.correct(&between, &fixed_q).filter(|_| q_out) {
                if inside(e.1, e.2) {
                    locus.points.push(LocusPoint { p: e.1, q: e.2, multiplier: mu });
                }
            }
            break;
        }
        let Some(nt) = fold.tangent(&na, &t) else {
            locus.end = no(nx.1, nx.2);
            break;
        };
        if t.dot(&nt) < 0.95 && ds > 4.0 * ds_min {
            ds *= 0.5;
            continue;
        }
        locus.points.push(LocusPoint { p: nx.1, q: nx.2, multiplier: mu });
        (x, t) = (nx, nt);
        ds = (ds * 1.5).min(ds_max);
    }
    locus
}
