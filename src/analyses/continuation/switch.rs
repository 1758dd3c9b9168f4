//! Branch switching at a branch point: the kernel of M − I gives the directions, one branch per
//! isotropy type, each held in its symmetry while it is followed.

use nalgebra::{DMatrix, DVector};

use super::corrector::{correct, march, tangent};
use super::{Branch, OrbitPoint, Row};
use crate::engine::orbit::{at, Condition};
use crate::physics::floquet::period_map;
use crate::physics::model::{Coupling, Physical};
use crate::physics::plan::Plan;

/// A direction off the branch point with the symmetry its branch is held in: pairs of
/// gyroscopes equal, or the half-period symmetry u(t + T/2) = −σ u(t).
struct Direction {
    v: DVector<f64>,
    equal: Vec<(usize, usize)>,
    half: Option<Vec<usize>>,
}

/// Whether the half-period symmetry u(t + T/2) = −σ u(t) is one of the discrete map's: a
/// bidirectional ring (σ a reflection of it), gyroscopes j and σ(j) alike, and an even number
/// of steps per period (the drive's sign flips at P/2 exactly).
fn has_half_symmetry(model: &Physical, plan: &Plan, sigma: &[usize]) -> bool {
    let r = model.ring::<f64>();
    r.coupling == Coupling::Bidirectional
        && r.alike_under(sigma)
        && plan.steps_per_period.is_multiple_of(2)
}

/// The reflection j → (r − j) mod N of the ring that turns the profile `c` into −c, if one
/// does.
fn reflection_negating(c: &[f64]) -> Option<Vec<usize>> {
    let n = c.len();
    let size = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (0..n)
        .map(|r| (0..n).map(|j| (r + n - j) % n).collect::<Vec<_>>())
        .find(|sigma| sigma.iter().enumerate().all(|(j, &k)| (c[k] + c[j]).abs() < 1e-9 * size))
}

/// For a 2-D kernel φ ⊗ span(cos qθ_j, sin qθ_j) (θ_j = 2πj/N, a Fourier mode q of the ring
/// with its two orientations): the mode φ of one gyroscope and the profiles of its isotropy
/// types, cos(qθ_j + α) for α = 0 (a reflection through a gyroscope keeps it), π/2 (one turns
/// it into −c) and, for even N, the same two about a reflection through a link (α = qπ/N,
/// qπ/N + π/2); profiles that a rotation or reflection of the ring maps onto an earlier one
/// (up to sign, the other half of the same pitchfork) are left out. None where the kernel is
/// not of that form.
fn isotropy_profiles(kernel: &[DVector<f64>], n: usize) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    let k = &kernel[0];
    let norm = |v: &DVector<f64>, j: usize| (0..4).map(|a| v[a * n + j].powi(2)).sum::<f64>();
    let j = (0..n).max_by(|&a, &b| norm(k, a).total_cmp(&norm(k, b)))?;
    let phi: Vec<f64> = (0..4).map(|a| k[a * n + j]).collect();
    let phi2: f64 = phi.iter().map(|v| v * v).sum();
    let profile = |v: &DVector<f64>| -> Vec<f64> {
        (0..n).map(|l| (0..4).map(|a| v[a * n + l] * phi[a]).sum::<f64>() / phi2).collect()
    };
    // Both kernel vectors must be φ ⊗ c, and their profiles one Fourier mode q.
    let theta = |l: usize| 2.0 * std::f64::consts::PI * l as f64 / n as f64;
    let c0 = profile(k);
    let q = (1..=n / 2).max_by(|&a, &b| {
        let power = |q: usize| {
            let (re, im) = c0.iter().enumerate().fold((0.0, 0.0), |(re, im), (l, c)| {
                (re + c * (q as f64 * theta(l)).cos(), im + c * (q as f64 * theta(l)).sin())
            });
            re * re + im * im
        };
        power(a).total_cmp(&power(b))
    })?;
    for v in kernel {
        let c = profile(v);
        let (a, b) = c.iter().enumerate().fold((0.0, 0.0), |(a, b), (l, c)| {
            let t = q as f64 * theta(l);
            (a + c * t.cos(), b + c * t.sin())
        });
        let (a, b) = (2.0 * a / n as f64, 2.0 * b / n as f64);
        let fit = (0..n).all(|l| {
            let t = q as f64 * theta(l);
            (a * t.cos() + b * t.sin() - c[l]).abs() < 1e-6 * (a.abs() + b.abs())
        });
        let kron =
            (0..n).all(|l| (0..4).all(|s| (v[s * n + l] - phi[s] * c[l]).abs() < 1e-6 * v.amax()));
        if !fit || !kron {
            return None;
        }
    }
    let half_pi = std::f64::consts::FRAC_PI_2;
    let mut alphas = vec![0.0, half_pi];
    if n.is_multiple_of(2) {
        let edge = q as f64 * std::f64::consts::PI / n as f64;
        alphas.extend([edge, edge + half_pi]);
    }
    let mut profiles: Vec<Vec<f64>> = Vec::new();
    for alpha in alphas {
        let c: Vec<f64> = (0..n).map(|l| (q as f64 * theta(l) + alpha).cos()).collect();
        let copy = |d: &Vec<f64>| {
            (0..n).any(|r| {
                [1.0, -1.0].iter().any(|&sign| {
                    let turned = (0..n).all(|l| (c[l] - sign * d[(l + r) % n]).abs() < 1e-9);
                    let mirrored = (0..n).all(|l| (c[l] - sign * d[(r + n - l) % n]).abs() < 1e-9);
                    turned || mirrored
                })
            })
        };
        if !profiles.iter().any(copy) {
            profiles.push(c);
        }
    }
    Some((phi, profiles))
}

/// Switch at the branch point `bp` of a branch onto the branches it meets: one per isotropy
/// type of the kernel of M − I (for N = 3 the (a, b, b) and (0, +s, −s) patterns, for a 1-D
/// kernel its vector), each followed within `range` from a first step along it.
pub fn switch(row: &Row, bp: &OrbitPoint, range: (f64, f64), parent: usize) -> Vec<Branch> {
    let Row { base, param, plan, settings, jac } = *row;
    let n = base.n;
    let dim = 4 * n;
    let model = at(base, param, bp.param);
    let (_, m) = period_map(&model, plan, &bp.state);
    let svd = (m - DMatrix::identity(dim, dim)).svd(true, true);
    let Some(vt) = svd.v_t else { return Vec::new() };
    let smax = svd.singular_values.max();
    let kernel: Vec<DVector<f64>> = (0..dim)
        .filter(|&i| svd.singular_values[i] < 1e-4 * smax)
        .map(|i| vt.row(i).transpose())
        .collect();
    let mut directions: Vec<Direction> =
        kernel.iter().map(|v| Direction { v: v.clone(), equal: Vec::new(), half: None }).collect();
    if kernel.len() == 2 {
        if let Some((phi, profiles)) = isotropy_profiles(&kernel, n) {
            // One branch per isotropy type of the 2-D kernel φ ⊗ c: a profile c with pairs of
            // gyroscopes alike is held in that subspace (below); one that a reflection σ of the
            // ring turns into −c (for N = 3 the (0, +s, −s) saddle) has no subspace of P (its
            // symmetry is spatio-temporal, u(t + T/2) = −σ u(t)) and is followed by its
            // half-period condition, without which the corrector slides along its nearly
            // neutral orientation mode onto a turned copy of another branch.
            directions = profiles
                .into_iter()
                .filter_map(|c| {
                    let v = DVector::from_fn(dim, |i, _| phi[i / n] * c[i % n]);
                    let v = &v / v.norm();
                    match reflection_negating(&c) {
                        None => Some(Direction { v, equal: Vec::new(), half: None }),
                        Some(sigma) => has_half_symmetry(&model, plan, &sigma)
                            .then_some(Direction { v, equal: Vec::new(), half: Some(sigma) }),
                    }
                })
                .collect();
        }
    }
    // Every pair of gyroscopes that a direction moves alike is held equal along its branch.
    for d in &mut directions {
        for j in 0..n {
            for k in j + 1..n {
                let gap: f64 = (0..4).map(|a| (d.v[a * n + j] - d.v[a * n + k]).powi(2)).sum();
                if gap.sqrt() < 1e-6 * d.v.norm() && !d.equal.contains(&(j, k)) {
                    d.equal.push((j, k));
                }
            }
        }
    }
    let scale = bp.state.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-3);
    directions
        .into_iter()
        .map(|d| {
            let f = Condition {
                equal: d.equal,
                half: d.half,
                jac,
                ..Condition::new(base, param, plan)
            };
            let mut branch = Branch {
                start: "BP",
                parent: Some(parent),
                points: Vec::new(),
                end: String::new(),
                symmetry: Default::default(),
            };
            let v = d.v;
            let mut t = DVector::zeros(dim + 1);
            t.rows_mut(0, dim).copy_from(&v);
            // A first step off the branch point along v, corrected on the plane across it.
            let mut h = 1e-2 * scale;
            let first = loop {
                let u: Vec<f64> = (0..dim).map(|i| bp.state[i] + h * v[i]).collect();
                if let Some((s, _)) = correct(&f, &u, bp.param, &t) {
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
            let Some(t) = tangent(&f, &first, &t) else {
                branch.end =
                    format!("a singular tangent off the BP at {} = {}", param.key(), bp.param);
                return branch;
            };
            march(&f, first, t, range, settings, branch)
        })
        .collect()
}
