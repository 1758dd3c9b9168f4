//! Frequency response of one gyroscope from the averaged equations (Appendix A of the paper).
//!
//! With the van der Pol variables u of x = u1 cos w_d t − u2 sin w_d t (and u3, u4 for y), the
//! averaged equations (A4), multiplied by 2w/ε (a positive factor), are F(u; w_d) = 0 with
//!
//! ```text
//! F1 = −a u1 + Δ u2 + g u3 − k r_x² u2        F3 = −g u1 − a u3 + Δ u4 − k r_y² u4
//! F2 = −Δ u1 − a u2 + g u4 + k r_x² u1 − A_d   F4 = −g u2 − Δ u3 − a u4 + k r_y² u3
//! ```
//!
//! in SI units: a = c w_d, Δ = m w_d² − κ, g = 2 m Ω_z w_d, k = 3μ/4 (derived anew here; it
//! agrees with (A4)). In complex form, z_x = u1 + i u2 and z_y = u3 + i u4 with
//! q(R) = −a − iΔ + i k R:  q(|z_x|²) z_x + g z_y = i A_d  and  q(|z_y|²) z_y = g z_x.
//! Eliminating z_x leaves one real polynomial of degree 9 in R_y = r_y² (degree 3 in r_x² when
//! Ω_z = 0), whose real roots ≥ 0 are every fixed point at that w_d ([`fixed_points`]).
//! [`branches`] follows them in w_d by pseudo-arclength continuation and locates the
//! saddle-nodes. The model drives with sin w_d t where the paper has cos: phases are those of
//! the paper's u (θ_x = atan2(u2, u1)), the amplitudes are the same.
//!
//! Everything is computed in scaled units: u = L U with L = A_d / (c w0), F / A_d, and the
//! continuation parameter p = (w_d − w0) m / c (the detuning in half-bandwidths).

use nalgebra::{DMatrix, Matrix4, Vector4, Vector5};

use crate::backend::Backend;
use crate::error::Error;
use crate::grid::{Grid, Param};
use crate::model::Physical;
use crate::observables::Status;
use crate::output::{cell, Table};
use crate::sweep::Sweep;

/// Parameters a response grid may sweep besides `drive_frequency` (the single gyroscope's).
pub const SECOND_AXES: [Param; 6] =
    [Param::Mass, Param::Damping, Param::Stiffness, Param::Cubic, Param::AD, Param::OmegaZ];

/// Checks a grid for `gyroscan response`: `drive_frequency` is the last axis, at most one
/// other axis (of [`SECOND_AXES`]), one gyroscope without mass spread, noise or `[initial]`.
/// Returns the message for the key at fault.
pub fn check(grid: &Grid) -> Result<(), (String, String)> {
    let swept: Vec<_> =
        grid.axes.iter().filter(|a| a.steps > 1 || a.param == Param::DriveFrequency).collect();
    match grid.axes.last() {
        Some(a) if a.param == Param::DriveFrequency => {}
        _ => {
            return Err((
                "axes.drive_frequency".into(),
                "gyroscan response needs a drive_frequency axis, written last in [axes]".into(),
            ))
        }
    }
    if let Some(a) =
        swept.iter().find(|a| a.param != Param::DriveFrequency && !SECOND_AXES.contains(&a.param))
    {
        return Err((
            format!("axes.{}", a.param.key()),
            "plays no part in one gyroscope's response; a second axis may be mass, damping, \
             stiffness, cubic, A_d or Omega_z"
                .into(),
        ));
    }
    if swept.len() > 2 {
        return Err((
            "axes".into(),
            "gyroscan response takes drive_frequency and at most one other axis".into(),
        ));
    }
    let b = &grid.base;
    if b.masses.is_some() || b.mass_spread != 0.0 {
        return Err((
            "model.mass_spread".into(),
            "the response is one gyroscope's: remove `masses` and `mass_spread`".into(),
        ));
    }
    if b.noise_d != 0.0 {
        return Err((
            "model.noise_D".into(),
            "the averaged equations have no noise: remove noise_D".into(),
        ));
    }
    if grid.initial.is_some() {
        return Err((
            "initial".into(),
            "the sweeps start from the seeded start: remove [initial]".into(),
        ));
    }
    // The scaled equations divide by A_d and by c: every value the grid gives them must be
    // nonzero, the fixed ones and those of a second axis.
    for i in 0..grid.len() {
        let m = grid.point(i).model;
        for (key, bad) in [("A_d", m.a_d == 0.0), ("damping", m.damping <= 0.0)] {
            if bad {
                let section =
                    if swept.iter().any(|a| a.param.key() == key) { "axes" } else { "model" };
                return Err((
                    format!("{section}.{key}"),
                    "the averaged response needs A_d != 0 and damping > 0".into(),
                ));
            }
        }
    }
    Ok(())
}

/// The CSV of `gyroscan response`: the averaged branches (and their saddle-nodes) of every
/// value of the second axis, then with `sweeps` the simulated up- and down-sweeps of w_d
/// (gyroscope 1 of an uncoupled pair) on `backend`.
pub fn table(grid: &Grid, backend: Option<&Backend>) -> Result<Table, Error> {
    let second = grid.axes.iter().find(|a| a.param != Param::DriveFrequency && a.steps > 1);
    let w_axis = grid.axes.last().expect("checked: drive_frequency is the last axis");
    let w_values = w_axis.values();
    let (lo, hi) = (
        w_values.iter().cloned().fold(f64::MAX, f64::min),
        w_values.iter().cloned().fold(f64::MIN, f64::max),
    );
    let mut header: Vec<String> = vec!["source".into()];
    if let Some(a) = second {
        header.push(a.param.key().into());
    }
    header.extend(
        [
            "drive_frequency",
            "branch",
            "kind",
            "r_x",
            "r_y",
            "theta_x",
            "theta_y",
            "stable",
            "status",
        ]
        .map(String::from),
    );
    let mut rows = Vec::new();
    let values = second.map_or(vec![f64::NAN], |a| a.values());
    for &v in &values {
        let mut model = grid.point(0).model;
        if let Some(a) = second {
            a.param.set(&mut model, v);
        }
        let avg = Averaged::new(&model);
        for (id, branch) in avg.branches(lo, hi, &w_values).iter().enumerate() {
            let kinds = branch
                .points
                .iter()
                .map(|p| (p, "point"))
                .chain(branch.saddle_nodes.iter().map(|p| (p, "saddle_node")));
            for (p, kind) in kinds {
                if p.w_d < lo || p.w_d > hi {
                    continue;
                }
                let mut r = vec!["averaged".to_string()];
                if second.is_some() {
                    r.push(cell(v));
                }
                r.extend([
                    cell(p.w_d),
                    id.to_string(),
                    kind.to_string(),
                    cell(p.r_x()),
                    cell(p.r_y()),
                    cell(p.theta_x()),
                    cell(p.theta_y()),
                    p.stable().to_string(),
                    "ok".to_string(),
                ]);
                rows.push(r);
            }
        }
    }
    if let Some(backend) = backend {
        for direction in [Sweep::Up, Sweep::Down] {
            let mut g = grid.clone();
            g.base.n = 2;
            g.base.lambda = 0.0;
            g.integration.sweep = direction;
            g.integration.floquet = false;
            let observed = backend.run(&g, 0..g.len())?;
            for (i, o) in observed.iter().enumerate() {
                let point = g.point(i);
                let mut r = vec![format!("sweep_{}", direction.name())];
                if let Some(a) = second {
                    r.push(cell(a.param.get(&point.model)));
                }
                let ok = o.status == Status::Ok;
                r.extend([
                    cell(point.model.drive_frequency),
                    String::new(),
                    "point".to_string(),
                    cell(o.amp_x[0]),
                    cell(o.amp_y[0]),
                    cell(o.phase_x[0]),
                    cell(o.phase_y[0]),
                    String::new(),
                    if ok { "ok" } else { "diverged" }.to_string(),
                ]);
                rows.push(r);
            }
        }
    }
    Ok(Table { header, rows })
}

/// The averaged single gyroscope in scaled units.
#[derive(Clone, Copy, Debug)]
pub struct Averaged {
    /// c w0 (N/m): the force unit of the scaled equations per unit of L.
    cw0: f64,
    /// w0 = sqrt(κ/m) (rad/s).
    pub w0: f64,
    /// c / m (rad/s): one unit of the continuation parameter p.
    half_bandwidth: f64,
    m: f64,
    c: f64,
    kappa: f64,
    /// k L² / (c w0).
    k: f64,
    omega_z: f64,
    /// L = A_d / (c w0) (m).
    pub length: f64,
}

/// One fixed point of the averaged equations.
#[derive(Clone, Debug, PartialEq)]
pub struct FixedPoint {
    /// Drive frequency (rad/s).
    pub w_d: f64,
    /// u1..u4 (m).
    pub u: [f64; 4],
    /// Largest real part of the Jacobian's eigenvalues, in units of the scaled equations
    /// (negative: stable).
    pub growth: f64,
}

impl FixedPoint {
    pub fn r_x(&self) -> f64 {
        self.u[0].hypot(self.u[1])
    }
    pub fn r_y(&self) -> f64 {
        self.u[2].hypot(self.u[3])
    }
    pub fn theta_x(&self) -> f64 {
        self.u[1].atan2(self.u[0])
    }
    pub fn theta_y(&self) -> f64 {
        self.u[3].atan2(self.u[2])
    }
    pub fn stable(&self) -> bool {
        self.growth < 0.0
    }
}

impl Averaged {
    /// The averaged equations of gyroscope `model` (its nominal mass; n, λ and noise play no
    /// part). Needs m, c, κ > 0 and A_d ≠ 0.
    pub fn new(model: &Physical) -> Averaged {
        let (m, c, kappa) = (model.mass, model.damping, model.stiffness);
        let w0 = (kappa / m).sqrt();
        let cw0 = c * w0;
        let length = model.a_d.abs() / cw0;
        Averaged {
            cw0,
            w0,
            half_bandwidth: c / m,
            m,
            c,
            kappa,
            k: 0.75 * model.cubic * length * length / cw0,
            omega_z: model.omega_z,
            length,
        }
    }

    /// Drive frequency of continuation parameter `p`.
    pub fn w_d(&self, p: f64) -> f64 {
        self.w0 + p * self.half_bandwidth
    }

    /// Continuation parameter of drive frequency `w_d`.
    pub fn p(&self, w_d: f64) -> f64 {
        (w_d - self.w0) / self.half_bandwidth
    }

    /// (a, Δ, g) scaled by c w0 at `w_d`, and their derivatives in p.
    fn coefficients(&self, w_d: f64) -> ([f64; 3], [f64; 3]) {
        let s = self.half_bandwidth;
        let a = self.c * w_d / self.cw0;
        let delta = (self.m * w_d * w_d - self.kappa) / self.cw0;
        let g = 2.0 * self.m * self.omega_z * w_d / self.cw0;
        let da = self.c * s / self.cw0;
        let dd = 2.0 * self.m * w_d * s / self.cw0;
        let dg = 2.0 * self.m * self.omega_z * s / self.cw0;
        ([a, delta, g], [da, dd, dg])
    }

    /// F(U; p) / A_d in scaled units.
    pub fn residual(&self, u: &Vector4<f64>, p: f64) -> Vector4<f64> {
        let ([a, d, g], _) = self.coefficients(self.w_d(p));
        let k = self.k;
        let rx = u[0] * u[0] + u[1] * u[1];
        let ry = u[2] * u[2] + u[3] * u[3];
        Vector4::new(
            -a * u[0] + d * u[1] + g * u[2] - k * rx * u[1],
            -d * u[0] - a * u[1] + g * u[3] + k * rx * u[0] - 1.0,
            -g * u[0] - a * u[2] + d * u[3] - k * ry * u[3],
            -g * u[1] - d * u[2] - a * u[3] + k * ry * u[2],
        )
    }

    /// ∂F/∂U (scaled): the Jacobian of the averaged flow up to the factor ε/(2w) > 0.
    pub fn jacobian(&self, u: &Vector4<f64>, p: f64) -> Matrix4<f64> {
        let ([a, d, g], _) = self.coefficients(self.w_d(p));
        let k = self.k;
        let (u1, u2, u3, u4) = (u[0], u[1], u[2], u[3]);
        let rx = u1 * u1 + u2 * u2;
        let ry = u3 * u3 + u4 * u4;
        #[rustfmt::skip]
        let j = Matrix4::new(
            -a - 2.0 * k * u1 * u2, d - k * (rx + 2.0 * u2 * u2), g, 0.0,
            -d + k * (rx + 2.0 * u1 * u1), -a + 2.0 * k * u1 * u2, 0.0, g,
            -g, 0.0, -a - 2.0 * k * u3 * u4, d - k * (ry + 2.0 * u4 * u4),
            0.0, -g, -d + k * (ry + 2.0 * u3 * u3), -a + 2.0 * k * u3 * u4,
        );
        j
    }

    /// ∂F/∂p (scaled).
    fn dp(&self, u: &Vector4<f64>, p: f64) -> Vector4<f64> {
        let (_, [da, dd, dg]) = self.coefficients(self.w_d(p));
        Vector4::new(
            -da * u[0] + dd * u[1] + dg * u[2],
            -dd * u[0] - da * u[1] + dg * u[3],
            -dg * u[0] - da * u[2] + dd * u[3],
            -dg * u[1] - dd * u[2] - da * u[3],
        )
    }

    /// Largest real part of the eigenvalues of the Jacobian at `u`.
    pub fn growth(&self, u: &Vector4<f64>, p: f64) -> f64 {
        self.jacobian(u, p).complex_eigenvalues().iter().map(|z| z.re).fold(f64::MIN, f64::max)
    }

    fn point(&self, u: &Vector4<f64>, p: f64) -> FixedPoint {
        let l = self.length;
        FixedPoint {
            w_d: self.w_d(p),
            u: [u[0] * l, u[1] * l, u[2] * l, u[3] * l],
            growth: self.growth(u, p),
        }
    }

    /// Every fixed point at drive frequency `w_d`, by increasing r_x.
    pub fn fixed_points(&self, w_d: f64) -> Vec<FixedPoint> {
        let p = self.p(w_d);
        let mut found: Vec<Vector4<f64>> = Vec::new();
        for u in self.candidates(w_d) {
            // Polish on the full equations; keep the distinct ones.
            let Some(u) = newton(|v| self.residual(v, p), |v| self.jacobian(v, p), u) else {
                continue;
            };
            if found.iter().all(|f| (f - u).norm() > 1e-7 * (1.0 + u.norm())) {
                found.push(u);
            }
        }
        let mut points: Vec<FixedPoint> = found.iter().map(|u| self.point(u, p)).collect();
        points.sort_by(|a, b| a.r_x().total_cmp(&b.r_x()));
        points
    }

    /// Starting guesses from the real roots of the eliminated polynomial.
    fn candidates(&self, w_d: f64) -> Vec<Vector4<f64>> {
        let ([a, d, g], _) = self.coefficients(w_d);
        let k = self.k;
        // q(R) = q0 + q1 R, as (re, im) pairs.
        let q0 = C(-a, -d);
        let q1 = C(0.0, k);
        let mut out = Vec::new();
        if g == 0.0 {
            // |q(Rx)|² Rx = 1: a cubic in Rx; z_y = 0, z_x = i / q(Rx).
            let abs2 = poly_abs2(&[q0, q1]);
            let mut cubic = poly_mul_real(&abs2, &[0.0, 1.0]);
            cubic[0] -= 1.0;
            for r in real_roots(&cubic) {
                let zx = C(0.0, 1.0).div(q0.add(q1.scale(r)));
                out.push(Vector4::new(zx.0, zx.1, 0.0, 0.0));
            }
            return out;
        }
        // Rx(R) = |q(R)|² R / g² (R = Ry); P(R) = q(Rx(R)) q(R) + g²; |P(R)|² R = g².
        let rx: Vec<f64> =
            poly_mul_real(&poly_abs2(&[q0, q1]), &[0.0, 1.0]).iter().map(|c| c / (g * g)).collect();
        let q_rx: Vec<C> = {
            let mut v: Vec<C> = rx.iter().map(|&c| q1.scale(c)).collect();
            v[0] = v[0].add(q0);
            v
        };
        let mut big_p = poly_mul(&q_rx, &[q0, q1]);
        big_p[0] = big_p[0].add(C(g * g, 0.0));
        let mut eq = poly_mul_real(&poly_abs2(&big_p), &[0.0, 1.0]);
        eq[0] -= g * g;
        for r in real_roots(&eq) {
            let pr = eval(&big_p, r);
            let zy = C(0.0, g).div(pr);
            let zx = C(0.0, 1.0).mul(q0.add(q1.scale(r))).div(pr);
            out.push(Vector4::new(zx.0, zx.1, zy.0, zy.1));
        }
        out
    }

    /// The branches of fixed points over `from..=to` (rad/s) by pseudo-arclength continuation,
    /// started from every fixed point found at the `seeds` frequencies that no branch traced
    /// so far passes through (so separate branches, such as the isola of Fig. 15, are found
    /// too). Each branch is its points in order along the curve, with its saddle-nodes.
    pub fn branches(&self, from: f64, to: f64, seeds: &[f64]) -> Vec<Branch> {
        let (p_lo, p_hi) = (self.p(from.min(to)), self.p(from.max(to)));
        let mut pending: Vec<(f64, Vector4<f64>)> = Vec::new();
        for &w in seeds {
            let p = self.p(w);
            for f in self.fixed_points(w) {
                let u = Vector4::from_column_slice(&f.u) / self.length;
                pending.push((p, u));
            }
        }
        let mut out = Vec::new();
        while let Some((p, u)) = pending.pop() {
            let (path, folds) = self.trace(u, p, p_lo, p_hi);
            // Drop the seeds this branch passes through.
            pending.retain(|(ps, us)| !on_path(self, &path, *ps, us));
            out.push(Branch {
                points: path
                    .iter()
                    .map(|v| self.point(&v.fixed_rows::<4>(0).into(), v[4]))
                    .collect(),
                saddle_nodes: folds
                    .iter()
                    .map(|v| self.point(&v.fixed_rows::<4>(0).into(), v[4]))
                    .collect(),
            });
        }
        out.sort_by(|a, b| {
            let key = |b: &Branch| b.points.iter().map(|p| p.w_d).fold(f64::MAX, f64::min);
            key(a).total_cmp(&key(b))
        });
        out
    }

    /// The extended Jacobian [∂F/∂U, ∂F/∂p] (4 × 5).
    fn extended(&self, v: &Vector5<f64>) -> nalgebra::SMatrix<f64, 4, 5> {
        let u: Vector4<f64> = v.fixed_rows::<4>(0).into();
        let mut j = nalgebra::SMatrix::<f64, 4, 5>::zeros();
        j.fixed_view_mut::<4, 4>(0, 0).copy_from(&self.jacobian(&u, v[4]));
        j.set_column(4, &self.dp(&u, v[4]));
        j
    }

    fn residual5(&self, v: &Vector5<f64>) -> Vector4<f64> {
        self.residual(&v.fixed_rows::<4>(0).into(), v[4])
    }

    /// The unit tangent at `v` in the orientation of `previous`.
    fn tangent(&self, v: &Vector5<f64>, previous: &Vector5<f64>) -> Option<Vector5<f64>> {
        let j = self.extended(v);
        let mut m = nalgebra::Matrix5::<f64>::zeros();
        m.fixed_view_mut::<4, 5>(0, 0).copy_from(&j);
        m.set_row(4, &previous.transpose());
        let t = m.lu().solve(&Vector5::new(0.0, 0.0, 0.0, 0.0, 1.0))?;
        let t = t.normalize();
        t.iter().all(|x| x.is_finite()).then_some(t)
    }

    /// Newton on F = 0 plus the arclength condition t·(v − v0) = s.
    fn correct(&self, v0: &Vector5<f64>, t: &Vector5<f64>, s: f64) -> Option<Vector5<f64>> {
        let mut v = v0 + t * s;
        for _ in 0..20 {
            let r = self.residual5(&v);
            let c = t.dot(&(v - v0)) - s;
            let mut m = nalgebra::Matrix5::<f64>::zeros();
            m.fixed_view_mut::<4, 5>(0, 0).copy_from(&self.extended(&v));
            m.set_row(4, &t.transpose());
            let rhs = Vector5::new(r[0], r[1], r[2], r[3], c);
            let dv = m.lu().solve(&rhs)?;
            v -= dv;
            if dv.norm() < 1e-12 * (1.0 + v.norm()) {
                return v.iter().all(|x| x.is_finite()).then_some(v);
            }
        }
        None
    }

    /// Follow the curve through (u, p) both ways until it leaves [p_lo, p_hi] or closes.
    /// Returns the points in order along the curve and the saddle-nodes on it.
    fn trace(
        &self,
        u: Vector4<f64>,
        p: f64,
        p_lo: f64,
        p_hi: f64,
    ) -> (Vec<Vector5<f64>>, Vec<Vector5<f64>>) {
        let start = Vector5::new(u[0], u[1], u[2], u[3], p);
        let mut halves = Vec::new();
        let mut folds = Vec::new();
        let mut closed = false;
        for direction in [1.0, -1.0] {
            let mut path = vec![start];
            if closed {
                halves.push(path);
                break;
            }
            let mut t = match self.tangent(&start, &Vector5::new(0.0, 0.0, 0.0, 0.0, direction)) {
                Some(t) => t,
                None => {
                    halves.push(path);
                    continue;
                }
            };
            let mut h: f64 = 0.02;
            let mut length = 0.0;
            let span = p_hi - p_lo;
            let max_length = 1000.0 * (1.0 + span);
            while length < max_length && path.len() < 200_000 {
                let v = *path.last().unwrap();
                let Some(next) = self.correct(&v, &t, h) else {
                    h *= 0.5;
                    if h < 1e-9 {
                        break;
                    }
                    continue;
                };
                let Some(t_next) = self.tangent(&next, &t) else { break };
                // Too sharp a turn: take a shorter step.
                if t.dot(&t_next) < 0.95 && h > 1e-6 {
                    h *= 0.5;
                    continue;
                }
                if (t[4] > 0.0) != (t_next[4] > 0.0) {
                    if let Some(f) = self.fold(&v, &t, h) {
                        folds.push(f);
                    }
                }
                length += h;
                path.push(next);
                t = t_next;
                h = (h * 1.3).min(0.05);
                if next[4] < p_lo || next[4] > p_hi {
                    break;
                }
                // Back at the start after going round: an isola.
                if length > 10.0 * h && (next - start).norm() < 1.5 * h {
                    closed = true;
                    path.push(start);
                    break;
                }
            }
            halves.push(path);
        }
        let mut back = halves.pop().unwrap_or_default();
        let forward = halves.pop().unwrap_or_default();
        back.reverse();
        back.pop();
        back.extend(forward);
        (back, folds)
    }

    /// The saddle-node between v (tangent t) and the corrected point at arclength h, where
    /// the tangent's p component vanishes (bisection).
    fn fold(&self, v: &Vector5<f64>, t: &Vector5<f64>, h: f64) -> Option<Vector5<f64>> {
        let (mut lo, mut hi) = (0.0, h);
        let sign = t[4] > 0.0;
        let mut best = None;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            let w = self.correct(v, t, mid)?;
            let tw = self.tangent(&w, t)?;
            if (tw[4] > 0.0) == sign {
                lo = mid;
            } else {
                hi = mid;
            }
            best = Some(w);
            if hi - lo < 1e-13 {
                break;
            }
        }
        best
    }
}

/// One branch of fixed points, ordered along the curve.
#[derive(Clone, Debug)]
pub struct Branch {
    pub points: Vec<FixedPoint>,
    pub saddle_nodes: Vec<FixedPoint>,
}

/// Whether the seed (p, u) lies on the branch `path`: some segment of the path brackets p and
/// the point interpolated there converges (Newton at fixed p) onto u.
fn on_path(avg: &Averaged, path: &[Vector5<f64>], p: f64, u: &Vector4<f64>) -> bool {
    path.windows(2).any(|w| {
        let (a, b) = (w[0], w[1]);
        if (a[4] - p) * (b[4] - p) > 0.0 {
            return false;
        }
        let s = if a[4] == b[4] { 0.0 } else { (p - a[4]) / (b[4] - a[4]) };
        let x: Vector4<f64> = (a + (b - a) * s).fixed_rows::<4>(0).into();
        newton(|v| avg.residual(v, p), |v| avg.jacobian(v, p), x)
            .is_some_and(|x| (x - u).norm() <= 1e-6 * (1.0 + u.norm()))
    })
}

/// Newton's method on a 4 × 4 system from `u`; `None` if it does not converge.
fn newton(
    f: impl Fn(&Vector4<f64>) -> Vector4<f64>,
    j: impl Fn(&Vector4<f64>) -> Matrix4<f64>,
    mut u: Vector4<f64>,
) -> Option<Vector4<f64>> {
    for _ in 0..50 {
        let du = j(&u).lu().solve(&f(&u))?;
        u -= du;
        if du.norm() <= 1e-13 * (1.0 + u.norm()) {
            return u.iter().all(|x| x.is_finite()).then_some(u);
        }
    }
    (f(&u).norm() < 1e-10).then_some(u)
}

/// A complex number (re, im), just what the elimination needs.
#[derive(Clone, Copy, Debug, PartialEq)]
struct C(f64, f64);

impl C {
    fn add(self, o: C) -> C {
        C(self.0 + o.0, self.1 + o.1)
    }
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn scale(self, s: f64) -> C {
        C(self.0 * s, self.1 * s)
    }
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
    }
}

/// Product of two complex polynomials (coefficients from the constant term up).
fn poly_mul(a: &[C], b: &[C]) -> Vec<C> {
    let mut out = vec![C(0.0, 0.0); a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] = out[i + j].add(x.mul(y));
        }
    }
    out
}

fn poly_mul_real(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// |P(R)|² for real R: P times its conjugate, a real polynomial.
fn poly_abs2(a: &[C]) -> Vec<f64> {
    let conj: Vec<C> = a.iter().map(|c| C(c.0, -c.1)).collect();
    poly_mul(a, &conj).iter().map(|c| c.0).collect()
}

fn eval(a: &[C], r: f64) -> C {
    a.iter().rev().fold(C(0.0, 0.0), |acc, &c| acc.scale(r).add(c))
}

/// Candidates for the real roots ≥ 0 of a real polynomial: the eigenvalues of the companion
/// matrix of the polynomial in a scaled variable (R = σρ, σ balancing the first and last
/// coefficients), each polished by Newton on the polynomial. Roots with an imaginary part
/// that is not small against their size are dropped; the caller polishes every candidate on
/// the full equations and keeps the distinct solutions.
fn real_roots(coefficients: &[f64]) -> Vec<f64> {
    let mut c = coefficients.to_vec();
    while c.len() > 1 && c.last() == Some(&0.0) {
        c.pop();
    }
    let d = c.len() - 1;
    if d == 0 {
        return Vec::new();
    }
    let sigma = if c[0] != 0.0 { (c[0] / c[d]).abs().powf(1.0 / d as f64) } else { 1.0 };
    let scaled: Vec<f64> = c.iter().enumerate().map(|(i, &x)| x * sigma.powi(i as i32)).collect();
    let lead = scaled[d];
    let mut m = DMatrix::<f64>::zeros(d, d);
    for i in 1..d {
        m[(i, i - 1)] = 1.0;
    }
    for i in 0..d {
        m[(i, d - 1)] = -scaled[i] / lead;
    }
    let value =
        |x: f64| scaled.iter().rev().fold((0.0, 0.0), |(v, dv), &k| (v * x + k, dv * x + v));
    m.complex_eigenvalues()
        .iter()
        .filter(|z| z.im.abs() <= 1e-3 * z.norm() + 1e-12 && z.re >= -1e-9)
        .map(|z| {
            let mut x = z.re.max(0.0);
            for _ in 0..30 {
                let (v, dv) = value(x);
                if dv == 0.0 {
                    break;
                }
                let step = v / dv;
                x -= step;
                if step.abs() <= 1e-15 * x.abs() {
                    break;
                }
            }
            x.max(0.0) * sigma
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The linear attractor of the averaged equations, derived here:
    /// z_x = −i A (a + iΔ) / ((a + iΔ)² + g²), so
    /// r_x = A sqrt(a² + Δ²) / Δ0 and r_y = g A / Δ0 with
    /// Δ0² = (a² + Δ² )² + g² (2a² − 2Δ² + g²) (the paper's Δ0; its r_x lacks the factor A_d).
    fn linear(model: &Physical, w_d: f64) -> (f64, f64) {
        let a = model.damping * w_d;
        let d = model.mass * w_d * w_d - model.stiffness;
        let g = 2.0 * model.mass * model.omega_z * w_d;
        let d0 = ((a * a + d * d).powi(2) + g * g * (2.0 * a * a - 2.0 * d * d + g * g)).sqrt();
        (model.a_d * (a * a + d * d).sqrt() / d0, g * model.a_d / d0)
    }

    #[test]
    fn without_the_cubic_term_the_response_is_the_linear_attractor() {
        let model = Physical { cubic: 0.0, ..Physical::default() };
        let avg = Averaged::new(&model);
        for w_d in [5.0e4, 5.13e4, 5.1472e4, 5.16e4, 5.3e4] {
            let f = avg.fixed_points(w_d);
            assert_eq!(f.len(), 1, "{w_d}: {f:?}");
            let (rx, ry) = linear(&model, w_d);
            assert!((f[0].r_x() / rx - 1.0).abs() < 1e-9, "{} vs {rx}", f[0].r_x());
            assert!((f[0].r_y() / ry - 1.0).abs() < 1e-9, "{} vs {ry}", f[0].r_y());
            assert!(f[0].stable());
        }
    }

    #[test]
    fn every_root_solves_the_averaged_equations() {
        let model = Physical { cubic: -200.0, omega_z: 100.0, ..Physical::default() };
        let avg = Averaged::new(&model);
        let mut most = 0;
        for i in 0..200 {
            let w_d = 5.0e4 + 15.0 * i as f64;
            let f = avg.fixed_points(w_d);
            most = most.max(f.len());
            for p in &f {
                let u = Vector4::from_column_slice(&p.u) / avg.length;
                assert!(avg.residual(&u, avg.p(w_d)).norm() < 1e-9);
            }
            // Fixed points come in odd numbers (the degree of the map is one).
            assert_eq!(f.len() % 2, 1, "{w_d}: {}", f.len());
        }
        assert!(most >= 3, "softening μ = −200 must fold the response: {most}");
    }
}
