//! The orbit condition of one model row, as `continue` (and its fold and branch-point loci)
//! corrects it: P(u; p) − u = 0, or on a branch with the spatio-temporal symmetry
//! u(t + T/2) = −σ u(t) (σ a permutation of the gyroscopes) the half-period condition
//! H(u; p) + σ u = 0, H the flow over the first half period: its solutions are the fixed points
//! of P with that symmetry, and the modes that break it (a buckled N = 3 ring's nearly neutral
//! orientation) are out of its kernel. The multipliers are those of the whole period either way:
//! M = (σ M_H)² on the symmetric branch. [`Condition::polish`] is plain Newton on it at fixed p;
//! the pseudo-arclength corrector that adds p is `continuation`'s.

use nalgebra::{DMatrix, DVector};

use super::batch::Batcher;
use crate::grid::Param;
use crate::physics::floquet::{flow, flow_map};
use crate::physics::model::Physical;
use crate::physics::plan::Plan;

/// The orbit condition of one row: the base model, the parameter, the plan, the symmetry it is
/// held in, and where its Jacobians come from.
pub struct Condition<'a> {
    pub base: &'a Physical,
    pub param: Param,
    pub plan: &'a Plan,
    /// Pairs of gyroscopes held equal (the isotropy subspace of a switched branch): Newton
    /// steps and tangents are projected onto it, so that a nearly neutral mode out of it (the
    /// orientation of a buckled N = 3 ring) cannot carry the branch onto another pattern.
    pub equal: Vec<(usize, usize)>,
    /// σ of a branch followed by its half-period condition (gyroscope j goes to `σ[j]`).
    pub half: Option<Vec<usize>>,
    /// Where the Jacobians come from: None, f64 on this thread with the residual; a batcher,
    /// the backend's (f32 on a GPU) for all rows at once, the residual staying f64 here.
    pub jac: Option<&'a Batcher<'a>>,
}

/// A point on the orbit condition with what a step from it needs.
pub struct Solved {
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
pub type Residual = (DVector<f64>, DMatrix<f64>, DVector<f64>, DMatrix<f64>);

/// The orbit condition at one (u, p): its residual, its Jacobians, the monodromy.
pub struct Eval {
    pub f: DVector<f64>,
    pub j: DMatrix<f64>,
    pub dp: DVector<f64>,
    pub m: DMatrix<f64>,
}

impl Eval {
    /// The point (u, p) this was evaluated at, with its Jacobians.
    pub fn solved(self, u: &[f64], p: f64) -> Solved {
        Solved { u: u.to_vec(), p, j: self.j, m: self.m, dp: self.dp }
    }
}

/// The model of `base` at `param` = `v`.
pub fn at(base: &Physical, param: Param, v: f64) -> Physical {
    let mut m = base.clone();
    param.set(&mut m, v);
    m
}

impl Condition<'_> {
    pub fn new<'a>(base: &'a Physical, param: Param, plan: &'a Plan) -> Condition<'a> {
        Condition { base, param, plan, equal: Vec::new(), half: None, jac: None }
    }

    /// The same condition with f64 Jacobians of its own (for locating special points).
    pub fn exact(&self) -> Condition<'_> {
        Condition {
            equal: self.equal.clone(),
            half: self.half.clone(),
            ..Condition::new(self.base, self.param, self.plan)
        }
    }

    /// Project the state part of `v` (its first 4N entries) orthogonally onto the subspace of
    /// `equal`: every class of gyroscopes the pairs join takes its mean.
    pub fn project(&self, v: &mut DVector<f64>) {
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
    pub fn eval(&self, u: &[f64], p: f64) -> Option<Eval> {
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
    pub fn residual(&self, u: &[f64], p: f64) -> Option<Residual> {
        self.eval(u, p).map(|e| (e.f, e.j, e.dp, e.m))
    }

    /// Newton at fixed p from `u`, its steps in the subspace of `equal`.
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
}

/// The pairs of gyroscopes whose four coordinates in `u` agree within `tol` of its size.
pub fn alike(u: &[f64], n: usize, tol: f64) -> Vec<(usize, usize)> {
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
