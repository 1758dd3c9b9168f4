//! Two-parameter continuation of a branch point (`gyroscan continue --locus PARAM2`): the curve
//! in (PARAM, PARAM2) along which the orbit of a branch keeps a real multiplier at +1, such as
//! λ_c(A_d) of the synchronized orbit (the paper's Fig. 7), followed as one curve by
//! pseudo-arclength instead of bisected row by row.
//!
//! On the branch's own symmetry subspace (all gyroscopes equal on the synchronized orbit) a
//! symmetry-breaking branch point is a regular point of the orbit: the orbit u(p, q) is found by
//! Newton at every (p, q) from the last one, and the curve is the zero set of the scalar test
//! function g(p, q) = μ* − 1, μ* the real multiplier nearest +1 of the whole ring (the one that
//! crosses). The curve is followed in coordinates scaled by the two axes' widths: predictor
//! along the tangent (∇g turned by 90°), Newton on [g = 0, the arclength plane] with ∇g from
//! central differences, the step grown after quick corrections and halved after failed ones.

use nalgebra::{Complex, DMatrix};

use super::{Branch, OrbitPoint};
use crate::engine::orbit::{at, Condition};
use crate::grid::Param;
use crate::output::{axis_cell, cell, Table};
use crate::physics::eigen::eigenvalues;
use crate::physics::floquet::REAL_TOL;
use crate::physics::model::Physical;
use crate::physics::plan::Plan;

/// How close to 1 the multiplier of a locus point is.
const ON_LOCUS: f64 = 1e-10;

/// A point of a locus.
#[derive(Clone, Debug)]
pub struct LocusPoint {
    /// The continued parameter (PARAM) and the second one (PARAM2).
    pub p: f64,
    pub q: f64,
    /// μ* there (1 within [`ON_LOCUS`]).
    pub multiplier: f64,
}

/// A followed locus: the branch whose branch point it continues, its points, why it ended.
#[derive(Clone, Debug)]
pub struct Locus {
    pub branch: usize,
    /// What is continued: `BP` or `LP`.
    pub kind: &'static str,
    pub points: Vec<LocusPoint>,
    pub end: String,
}

/// The ring of a row at (p, q).
struct Plane<'a> {
    base: &'a Physical,
    params: (Param, Param),
    plan: &'a Plan,
    branch: &'a Branch,
    /// The axes' widths: the curve is followed in (p / wp, q / wq).
    widths: (f64, f64),
}

impl Plane<'_> {
    /// g(p, q) = μ* − 1 and the orbit, by Newton from `u` in the branch's subspace.
    fn g(&self, p: f64, q: f64, u: &[f64]) -> Option<(f64, Vec<f64>)> {
        let model = at(self.base, self.params.1, q);
        let f = Condition {
            equal: self.branch.symmetry.equal.clone(),
            half: self.branch.symmetry.half.clone(),
            ..Condition::new(&model, self.params.0, self.plan)
        };
        let s = f.polish(u, p)?;
        let mu = nearest_one(&s.m)?;
        Some((mu - 1.0, s.u))
    }

    /// ∇g in the scaled coordinates, by central differences.
    fn gradient(&self, p: f64, q: f64, u: &[f64]) -> Option<(f64, f64)> {
        let (wp, wq) = self.widths;
        let h = 1e-5;
        let gp = self.g(p + h * wp, q, u)?.0 - self.g(p - h * wp, q, u)?.0;
        let gq = self.g(p, q + h * wq, u)?.0 - self.g(p, q - h * wq, u)?.0;
        Some((gp / (2.0 * h), gq / (2.0 * h)))
    }

    /// Newton on [g = 0, t · (x − x̂) = 0] from the predictor x̂ = (p, q) (scaled), with the
    /// gradient `grad` held (a chord method).
    fn correct(
        &self,
        (p, q): (f64, f64),
        t: (f64, f64),
        grad: (f64, f64),
        u: &[f64],
    ) -> Option<(f64, f64, f64, Vec<f64>)> {
        let (wp, wq) = self.widths;
        let (p0, q0) = (p, q);
        let (mut p, mut q, mut u) = (p, q, u.to_vec());
        for _ in 0..12 {
            let (g, v) = self.g(p, q, &u)?;
            u = v;
            if g.abs() < ON_LOCUS {
                return Some((p, q, 1.0 + g, u));
            }
            // [gp gq; tp tq] (dp, dq) = (−g, −t·(x − x̂)), in scaled units.
            let along = t.0 * (p - p0) / wp + t.1 * (q - q0) / wq;
            let det = grad.0 * t.1 - grad.1 * t.0;
            if det.abs() < 1e-14 {
                return None;
            }
            let dp = (-g * t.1 + along * grad.1) / det;
            let dq = (-grad.0 * along + t.0 * g) / det;
            if !(dp.is_finite() && dq.is_finite()) {
                return None;
            }
            (p, q) = (p + dp * wp, q + dq * wq);
        }
        None
    }
}

/// The real multiplier of `m` nearest +1.
pub(super) fn nearest_one(m: &DMatrix<f64>) -> Option<f64> {
    let eig: Vec<Complex<f64>> = eigenvalues(m)?;
    eig.iter()
        .filter(|z| z.re > 0.0 && z.im.abs() <= REAL_TOL * z.norm().max(1e-300))
        .map(|z| z.re)
        .min_by(|a, b| (a - 1.0).abs().total_cmp(&(b - 1.0).abs()))
}

/// Follow the locus of the branch point `bp` of `branch` (branch number `k` of its row) in
/// (`params.0`, `params.1`) from q = `ranges.1.0` towards `ranges.1.1`, within both ranges.
pub fn follow_locus(
    base: &Physical,
    plan: &Plan,
    params: (Param, Param),
    (k, branch): (usize, &Branch),
    bp: &OrbitPoint,
    ranges: ((f64, f64), (f64, f64)),
    max_points: usize,
) -> Locus {
    let ((p_from, p_to), (q_from, q_to)) = ranges;
    let widths = ((p_to - p_from).abs(), (q_to - q_from).abs());
    let plane = Plane { base, params, plan, branch, widths };
    let mut locus = Locus { branch: k, kind: "BP", points: Vec::new(), end: String::new() };
    let (pk, qk) = (params.0.key(), params.1.key());
    let inside = |p: f64, q: f64| {
        (p_from.min(p_to)..=p_from.max(p_to)).contains(&p)
            && (q_from.min(q_to)..=q_from.max(q_to)).contains(&q)
    };
    let no = |p: f64, q: f64| format!("no convergence at {pk} = {p}, {qk} = {q}");
    // The branch point itself, on the locus exactly (it was located on the branch to the
    // counting margin): corrected in p at fixed q.
    let (p, q) = (bp.param, q_from);
    let Some(grad) = plane.gradient(p, q, &bp.state) else {
        locus.end = no(p, q);
        return locus;
    };
    let Some((mut p, mut q, mu, mut u)) = plane.correct((p, q), (0.0, 1.0), grad, &bp.state) else {
        locus.end = no(p, q);
        return locus;
    };
    locus.points.push(LocusPoint { p, q, multiplier: mu });
    let sign = (q_to - q_from).signum();
    let mut grad = grad;
    let mut t = (-grad.1, grad.0);
    let norm = t.0.hypot(t.1);
    t = (t.0 / norm, t.1 / norm);
    if t.1 * sign < 0.0 {
        t = (-t.0, -t.1);
    }
    let (mut ds, ds_min, ds_max) = (0.02, 1e-6, 0.05);
    loop {
        if locus.points.len() >= max_points {
            locus.end = format!("the limit of {max_points} points per curve");
            break;
        }
        let pred = (p + ds * t.0 * widths.0, q + ds * t.1 * widths.1);
        let Some((np, nq, mu, nu)) = plane.correct(pred, t, grad, &u) else {
            ds *= 0.5;
            if ds < ds_min {
                locus.end = no(p, q);
                break;
            }
            continue;
        };
        if !inside(np, nq) {
            let q_out = !(q_from.min(q_to)..=q_from.max(q_to)).contains(&nq);
            locus.end = match q_out {
                true => format!("the end of the {qk} range"),
                false => format!("the end of the {pk} range"),
            };
            // The curve's last point on the range's edge in q, where it crosses it there.
            let edge = if nq > q_from.max(q_to) { q_from.max(q_to) } else { q_from.min(q_to) };
            let w = (edge - q) / (nq - q);
            let at_edge = plane.correct((p + w * (np - p), edge), (0.0, 1.0), grad, &u);
            if let Some((ep, eq, mu, _)) = at_edge.filter(|e| q_out && inside(e.0, e.1)) {
                locus.points.push(LocusPoint { p: ep, q: eq, multiplier: mu });
            }
            break;
        }
        let Some(ng) = plane.gradient(np, nq, &nu) else {
            locus.end = no(np, nq);
            break;
        };
        let norm = ng.0.hypot(ng.1);
        let mut nt = (-ng.1 / norm, ng.0 / norm);
        if nt.0 * t.0 + nt.1 * t.1 < 0.0 {
            nt = (-nt.0, -nt.1);
        }
        // A step over which the curve turned by more than ~18°: taken again, shorter.
        if nt.0 * t.0 + nt.1 * t.1 < 0.95 && ds > 4.0 * ds_min {
            ds *= 0.5;
            continue;
        }
        locus.points.push(LocusPoint { p: np, q: nq, multiplier: mu });
        (p, q, u, grad, t) = (np, nq, nu, ng, nt);
        ds = (ds * 1.5).min(ds_max);
    }
    locus
}

/// The CSV of `continue --locus`: one row per locus point, laid out as `gyroscan boundary`'s
/// (the other axes, PARAM2, then PARAM_c), so that `plot --boundary` draws it over a map.
/// `rows` holds each row's other-axis cells and its loci.
pub fn locus_table(
    others: &[Param],
    params: (Param, Param),
    rows: &[(Vec<f64>, Vec<Locus>)],
) -> Table {
    let mut header: Vec<String> = ["curve", "branch", "kind"].map(String::from).to_vec();
    header.extend(others.iter().map(|p| p.key().to_string()));
    header.push(params.1.key().to_string());
    header.push(format!("{}_c", params.0.key()));
    header.extend(["multiplier", "point_type"].map(String::from));
    let mut out = Vec::new();
    let mut curve = 0;
    for (coords, loci) in rows {
        for l in loci {
            for (i, pt) in l.points.iter().enumerate() {
                let mut r = vec![curve.to_string(), l.branch.to_string(), l.kind.to_string()];
                r.extend(others.iter().zip(coords).map(|(&p, &v)| axis_cell(p, v)));
                r.push(cell(pt.q));
                r.push(cell(pt.p));
                r.push(cell(pt.multiplier));
                r.push(if i + 1 == l.points.len() { "end" } else { "" }.to_string());
                out.push(r);
            }
            curve += 1;
        }
    }
    Table { header, rows: out }
}
