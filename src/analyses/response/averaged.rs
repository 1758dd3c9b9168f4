//! The averaged equations of one gyroscope in scaled units: residual, Jacobian, stability,
//! and every fixed point at one drive frequency from the roots of the eliminated polynomial.

use nalgebra::{Complex, DMatrix, Matrix4, Vector4};

use super::polynomial::{eval, poly_abs2, poly_mul, poly_mul_real, real_roots};
use crate::physics::eigen::eigenvalues;
use crate::physics::model::Physical;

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
    pub(super) fn dp(&self, u: &Vector4<f64>, p: f64) -> Vector4<f64> {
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
        let j = self.jacobian(u, p);
        match eigenvalues(&DMatrix::from_column_slice(4, 4, j.as_slice())) {
            Some(z) => z.iter().map(|z| z.re).fold(f64::MIN, f64::max),
            None => f64::NAN,
        }
    }

    pub(super) fn point(&self, u: &Vector4<f64>, p: f64) -> FixedPoint {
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
        // q(R) = q0 + q1 R.
        let q0 = Complex::new(-a, -d);
        let q1 = Complex::new(0.0, k);
        let mut out = Vec::new();
        if g == 0.0 {
            // |q(Rx)|² Rx = 1: a cubic in Rx; z_y = 0, z_x = i / q(Rx).
            let abs2 = poly_abs2(&[q0, q1]);
            let mut cubic = poly_mul_real(&abs2, &[0.0, 1.0]);
            cubic[0] -= 1.0;
            for r in real_roots(&cubic) {
                let zx = Complex::new(0.0, 1.0) / (q0 + q1 * r);
                out.push(Vector4::new(zx.re, zx.im, 0.0, 0.0));
            }
            return out;
        }
        // Rx(R) = |q(R)|² R / g² (R = Ry); P(R) = q(Rx(R)) q(R) + g²; |P(R)|² R = g².
        let rx: Vec<f64> =
            poly_mul_real(&poly_abs2(&[q0, q1]), &[0.0, 1.0]).iter().map(|c| c / (g * g)).collect();
        let q_rx: Vec<Complex<f64>> = {
            let mut v: Vec<Complex<f64>> = rx.iter().map(|&c| q1 * c).collect();
            v[0] += q0;
            v
        };
        let mut big_p = poly_mul(&q_rx, &[q0, q1]);
        big_p[0] += Complex::new(g * g, 0.0);
        let mut eq = poly_mul_real(&poly_abs2(&big_p), &[0.0, 1.0]);
        eq[0] -= g * g;
        for r in real_roots(&eq) {
            let pr = eval(&big_p, r);
            let zy = Complex::new(0.0, g) / pr;
            let zx = Complex::new(0.0, 1.0) * (q0 + q1 * r) / pr;
            out.push(Vector4::new(zx.re, zx.im, zy.re, zy.im));
        }
        out
    }
}

/// Newton's method on a 4 × 4 system from `u`; `None` if it does not converge.
pub(super) fn newton(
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
