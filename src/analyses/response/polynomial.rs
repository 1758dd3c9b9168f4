//! The polynomial algebra of the elimination: products, |P|², evaluation (complex
//! coefficients, nalgebra's `Complex`), and the real roots ≥ 0 of a real polynomial.

use nalgebra::{Complex, DMatrix};

use crate::physics::eigen::eigenvalues;

type C = Complex<f64>;

/// Product of two complex polynomials (coefficients from the constant term up).
pub(super) fn poly_mul(a: &[C], b: &[C]) -> Vec<C> {
    let mut out = vec![C::new(0.0, 0.0); a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// Product of two real polynomials.
pub(super) fn poly_mul_real(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// |P(R)|² for real R: P times its conjugate, a real polynomial.
pub(super) fn poly_abs2(a: &[C]) -> Vec<f64> {
    let conj: Vec<C> = a.iter().map(|c| c.conj()).collect();
    poly_mul(a, &conj).iter().map(|c| c.re).collect()
}

/// P(r) for real r (Horner).
pub(super) fn eval(a: &[C], r: f64) -> C {
    a.iter().rev().fold(C::new(0.0, 0.0), |acc, &c| acc * r + c)
}

/// Candidates for the real roots ≥ 0 of a real polynomial: the eigenvalues of the companion
/// matrix of the polynomial in a scaled variable (R = σρ, σ balancing the first and last
/// coefficients), each polished by Newton on the polynomial. Roots with an imaginary part
/// that is not small against their size are dropped; the caller polishes every candidate on
/// the full equations and keeps the distinct solutions.
pub(super) fn real_roots(coefficients: &[f64]) -> Vec<f64> {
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
    // No candidates where the eigenvalues cannot be computed (src/physics/eigen.rs; not seen for a
    // companion matrix here): the caller then finds no root of this polynomial.
    eigenvalues(&m)
        .unwrap_or_default()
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
