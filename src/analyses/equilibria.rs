//! Mean-value equilibria of the ring, eq. (B2a) of the paper:
//! κ x_j + μ x_j³ − λ (x_{j+1} − 2 x_j + x_{j−1}) = 0, j = 1..N (indices mod N).
//!
//! These are the critical points of V(x) = Σ_j (κ x_j²/2 + μ x_j⁴/4) + (λ/2) Σ_j (x_{j+1} − x_j)².
//! All of them are found by a total-degree homotopy: the 3^N solutions of x_j³ = 1 are followed
//! from t = 0 to t = 1 along H(x, t) = (1 − t) γ G(x) + t F(x) in complex arithmetic (γ a fixed
//! complex constant, the "gamma trick", so that no path meets a singularity). With μ ≠ 0 the
//! highest-degree part μ x_j³ vanishes only at x = 0, so F has no solutions at infinity and
//! every one of its 3^N solutions (with multiplicity) ends a path; the real ones are kept.
//!
//! Stability is that of the equilibrium of the unforced, damped ring m x'' + c x' + ∇V = 0
//! (the Coriolis terms are gyroscopic and do not change it): stable where the Hessian
//! diag(κ + 3μ x_j²) + λ L (L the ring's graph Laplacian) is positive definite.

use nalgebra::{Complex, DMatrix, DVector};

use crate::output::{cell, Table};
use crate::physics::eigen::symmetric_eigenvalues;

type Cx = Complex<f64>;

/// One real equilibrium.
#[derive(Clone, Debug, PartialEq)]
pub struct Equilibrium {
    /// x_1..x_N (m).
    pub x: Vec<f64>,
    /// Number of negative eigenvalues of the Hessian of V (0: stable).
    pub unstable_directions: usize,
}

impl Equilibrium {
    pub fn stable(&self) -> bool {
        self.unstable_directions == 0
    }

    /// The equilibrium's shape: `0` for a gyroscope at zero, letters for the distinct nonzero
    /// values in order of first appearance (set II of the paper for N = 3 is `0ab`).
    pub fn pattern(&self) -> String {
        let scale = self.x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let tol = 1e-9 * scale.max(f64::MIN_POSITIVE);
        let mut seen: Vec<f64> = Vec::new();
        self.x
            .iter()
            .map(|&v| {
                if v.abs() <= tol {
                    return '0';
                }
                let k = match seen.iter().position(|&s| (s - v).abs() <= tol) {
                    Some(k) => k,
                    None => {
                        seen.push(v);
                        seen.len() - 1
                    }
                };
                (b'a' + k as u8) as char
            })
            .collect()
    }
}

/// The ring stencil x_{j+1} − 2 x_j + x_{j−1} (for N = 2 both neighbours are the other one).
fn stencil<T: Copy + std::ops::Add<Output = T> + std::ops::Sub<Output = T>>(
    x: &[T],
    j: usize,
) -> T {
    let n = x.len();
    x[(j + 1) % n] - x[j] - x[j] + x[(j + n - 1) % n]
}

/// Every real solution of (B2a) for ring size `n`, sorted; `mu` must be nonzero.
pub fn solve(n: usize, kappa: f64, mu: f64, lambda: f64) -> Vec<Equilibrium> {
    assert!(mu != 0.0 && n >= 2);
    // x = s ξ, F / (μ s³): ξ_j³ + a ξ_j − b stencil_j(ξ) with a = κ/(μ s²), b = λ/(μ s²).
    let s = (kappa.abs().max(lambda.abs()).max(f64::MIN_POSITIVE) / mu.abs()).sqrt();
    let (a, b) = (kappa / (mu * s * s), lambda / (mu * s * s));
    let f = |x: &[Cx]| -> DVector<Cx> {
        DVector::from_fn(n, |j, _| x[j] * x[j] * x[j] + x[j] * a - stencil(x, j) * b)
    };
    let jac = |x: &[Cx]| -> DMatrix<Cx> {
        let mut m = DMatrix::from_element(n, n, Cx::new(0.0, 0.0));
        for j in 0..n {
            m[(j, j)] += x[j] * x[j] * 3.0 + a + 2.0 * b;
            m[(j, (j + 1) % n)] -= Cx::new(b, 0.0);
            m[(j, (j + n - 1) % n)] -= Cx::new(b, 0.0);
        }
        m
    };
    let gamma = Cx::from_polar(1.0, 0.712_345_678);
    let roots = [
        Cx::new(1.0, 0.0),
        Cx::from_polar(1.0, 2.0 * std::f64::consts::PI / 3.0),
        Cx::from_polar(1.0, -2.0 * std::f64::consts::PI / 3.0),
    ];
    let mut real: Vec<Vec<f64>> = Vec::new();
    for index in 0..3usize.pow(n as u32) {
        let start: Vec<Cx> = (0..n).map(|j| roots[index / 3usize.pow(j as u32) % 3]).collect();
        let Some(end) = track(&start, gamma, &f, &jac) else { continue };
        let scale = end.iter().fold(1.0f64, |m, z| m.max(z.norm()));
        if end.iter().any(|z| z.im.abs() > 1e-6 * scale) {
            continue;
        }
        // Polish the real solution in real arithmetic.
        let mut x: Vec<f64> = end.iter().map(|z| z.re).collect();
        for _ in 0..20 {
            let xc: Vec<Cx> = x.iter().map(|&v| Cx::new(v, 0.0)).collect();
            let Some(dx) = jac(&xc).lu().solve(&f(&xc)) else { break };
            for (v, d) in x.iter_mut().zip(dx.iter()) {
                *v -= d.re;
            }
            if dx.norm() < 1e-15 * scale {
                break;
            }
        }
        if !x.iter().all(|v| v.is_finite()) {
            continue;
        }
        // Zero to rounding (the trivial solution, set II's gyroscope at rest): exactly zero.
        for v in x.iter_mut() {
            if v.abs() < 1e-10 {
                *v = 0.0;
            }
        }
        if real.iter().all(|r| {
            r.iter().zip(&x).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max) > 1e-7 * scale
        }) {
            real.push(x);
        }
    }
    let mut out: Vec<Equilibrium> = real
        .into_iter()
        .map(|xi| {
            let x: Vec<f64> = xi.iter().map(|v| v * s).collect();
            // A finite x (the others were dropped above) has a finite Hessian.
            let unstable_directions = symmetric_eigenvalues(&hessian(&x, kappa, mu, lambda))
                .unwrap_or_default()
                .iter()
                .filter(|&&e| e < 0.0)
                .count();
            Equilibrium { x, unstable_directions }
        })
        .collect();
    out.sort_by(|p, q| {
        p.unstable_directions.cmp(&q.unstable_directions).then_with(|| {
            p.x.iter()
                .zip(&q.x)
                .map(|(a, b)| a.total_cmp(b))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    });
    out
}

/// Hessian of V at x: diag(κ + 3μ x_j²) + λ L.
pub fn hessian(x: &[f64], kappa: f64, mu: f64, lambda: f64) -> DMatrix<f64> {
    let n = x.len();
    let mut h = DMatrix::zeros(n, n);
    for j in 0..n {
        h[(j, j)] += kappa + 3.0 * mu * x[j] * x[j] + 2.0 * lambda;
        h[(j, (j + 1) % n)] -= lambda;
        h[(j, (j + n - 1) % n)] -= lambda;
    }
    h
}

/// Follow one homotopy path from t = 0 to 1 (Euler predictor, Newton corrector, adaptive
/// step); the end point polished by Newton on F, or `None` if the path was lost.
fn track(
    start: &[Cx],
    gamma: Cx,
    f: &dyn Fn(&[Cx]) -> DVector<Cx>,
    jac: &dyn Fn(&[Cx]) -> DMatrix<Cx>,
) -> Option<Vec<Cx>> {
    let n = start.len();
    let g = |x: &[Cx]| DVector::from_fn(n, |j, _| x[j] * x[j] * x[j] - 1.0);
    let gjac = |x: &[Cx]| {
        DMatrix::from_fn(n, n, |i, j| if i == j { x[j] * x[j] * 3.0 } else { Cx::new(0.0, 0.0) })
    };
    let h = |x: &[Cx], t: f64| g(x) * (gamma * (1.0 - t)) + f(x) * Cx::new(t, 0.0);
    let hx = |x: &[Cx], t: f64| gjac(x) * (gamma * (1.0 - t)) + jac(x) * Cx::new(t, 0.0);
    let ht = |x: &[Cx]| f(x) - g(x) * gamma;
    let mut x = DVector::from_column_slice(start);
    let (mut t, mut dt) = (0.0f64, 0.01f64);
    let mut steps = 0;
    while t < 1.0 {
        steps += 1;
        if steps > 100_000 || dt < 1e-14 {
            return None;
        }
        let step = dt.min(1.0 - t);
        // Predictor: dx/dt = −H_x⁻¹ H_t.
        let v = hx(x.as_slice(), t).lu().solve(&ht(x.as_slice()))?;
        let mut y = &x - v * Cx::new(step, 0.0);
        let t1 = t + step;
        let mut converged = false;
        for _ in 0..4 {
            let d = hx(y.as_slice(), t1).lu().solve(&h(y.as_slice(), t1))?;
            y -= &d;
            if d.norm() < 1e-9 * (1.0 + y.norm()) {
                converged = true;
                break;
            }
        }
        if !converged || (&y - &x).norm() > 0.5 * (1.0 + x.norm()) {
            dt = step * 0.5;
            continue;
        }
        x = y;
        t = t1;
        dt = (step * 1.5).min(0.05);
    }
    for _ in 0..30 {
        let Some(d) = jac(x.as_slice()).lu().solve(&f(x.as_slice())) else { break };
        x -= &d;
        if d.norm() < 1e-14 * (1.0 + x.norm()) {
            break;
        }
    }
    x.iter().all(|z| z.re.is_finite() && z.im.is_finite()).then(|| x.iter().copied().collect())
}

/// The CSV of `gyroscan equilibria` for a ring of `n`: x_1 … x_n, pattern,
/// unstable_directions, stable.
pub fn table(n: usize, found: &[Equilibrium]) -> Table {
    let mut header: Vec<String> = (1..=n).map(|j| format!("x_{j}")).collect();
    header.extend(["pattern", "unstable_directions", "stable"].map(String::from));
    let rows = found
        .iter()
        .map(|e| {
            let mut r: Vec<String> = e.x.iter().map(|&v| cell(v)).collect();
            r.extend([e.pattern(), e.unstable_directions.to_string(), e.stable().to_string()]);
            r
        })
        .collect();
    Table { header, rows }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KAPPA: f64 = 2.6494;

    /// Appendix B, N = 3: with κ + 3λ < 0 the solutions include set II,
    /// x = (0, s, −s) and its rotations with s = sqrt(−(κ + 3λ)/μ).
    #[test]
    fn n3_has_set_two_when_kappa_plus_three_lambda_is_negative() {
        let (mu, lambda) = (2.933, -1.2);
        assert!(KAPPA + 3.0 * lambda < 0.0);
        let s = (-(KAPPA + 3.0 * lambda) / mu).sqrt();
        let found = solve(3, KAPPA, mu, lambda);
        for shift in 0..3 {
            for sign in [1.0, -1.0] {
                let mut want = [0.0; 3];
                want[(shift + 1) % 3] = sign * s;
                want[(shift + 2) % 3] = -sign * s;
                assert!(
                    found.iter().any(|e| e.x.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-9)),
                    "missing {want:?} in {found:?}"
                );
            }
        }
        let set_two = found
            .iter()
            .filter(|e| e.pattern() == "0ab" || e.pattern() == "a0b" || e.pattern() == "ab0")
            .count();
        assert_eq!(set_two, 6);
        // Every solution solves (B2a).
        for e in &found {
            for j in 0..3 {
                let r = KAPPA * e.x[j] + mu * e.x[j].powi(3) - lambda * stencil(&e.x, j);
                assert!(r.abs() < 1e-10, "{e:?}");
            }
        }
    }

    /// μ > 0 and κ + 3λ > 0: V is strictly convex, the trivial equilibrium is the only one.
    #[test]
    fn n3_has_only_the_trivial_one_when_v_is_convex() {
        for lambda in [-0.5, 0.0, 0.7] {
            let found = solve(3, KAPPA, 2.933, lambda);
            assert_eq!(found.len(), 1, "λ = {lambda}: {found:?}");
            assert!(found[0].x.iter().all(|v| v.abs() < 1e-12));
            assert!(found[0].stable());
        }
    }

    /// For μ < 0 (softening) every path ends at a real solution for small |λ|: 3^N of them,
    /// products of the single well's 0 and ±sqrt(−κ/μ), perturbed.
    #[test]
    fn softening_uncoupled_ring_has_all_three_to_the_n() {
        let found = solve(4, KAPPA, -2.933, 1e-3);
        assert_eq!(found.len(), 81);
        assert_eq!(found.iter().filter(|e| e.stable()).count(), 1, "only the origin is a minimum");
    }
}
