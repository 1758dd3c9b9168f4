//! The CPU backend's kernel: [`LANES`] rings integrated side by side in a structure-of-arrays
//! layout, so that the inner loops run over rings and LLVM vectorizes them (AVX-512 or AVX2
//! chosen at run time).
//!
//! Every lane performs exactly the operations of the scalar reference
//! ([`crate::integration::integrate`] with [`crate::model::ring::ring_rhs`] and
//! [`crate::model::Rk4`]) in the same order, and Rust never contracts a multiply and an add into
//! an FMA on its own, so each lane's result is bit-for-bit the scalar one (a test checks this).

use crate::integration::{step, Integration, DIVERGENCE_BOUND};
use crate::model::{Coupling, DriveTable, Physical, RingParams};
use crate::observables::{self, Observables, Sums};

/// Rings per kernel call: one AVX-512 register of f64.
pub const LANES: usize = 8;
type Lane = [f64; LANES];

const ZERO: Lane = [0.0; LANES];

/// Coefficients of `LANES` rings, gyroscope-major: `damping[j][l]` is γ_j of ring l.
struct LaneParams {
    n: usize,
    coupling: Coupling,
    damping: Vec<Lane>,
    stiffness: Vec<Lane>,
    cubic: Vec<Lane>,
    force: Vec<Lane>,
    lambda: Vec<Lane>,
    coriolis: Lane,
    h: Lane,
}

impl LaneParams {
    fn new(models: &[Physical], plan: &Integration) -> LaneParams {
        let rings: Vec<RingParams<f64>> = models.iter().map(|m| m.ring()).collect();
        let n = rings[0].n;
        let per = |f: &dyn Fn(&RingParams<f64>, usize) -> f64| -> Vec<Lane> {
            (0..n).map(|j| std::array::from_fn(|l| f(&rings[l], j))).collect()
        };
        LaneParams {
            n,
            coupling: rings[0].coupling,
            damping: per(&|r, j| r.damping[j]),
            stiffness: per(&|r, j| r.stiffness[j]),
            cubic: per(&|r, j| r.cubic[j]),
            force: per(&|r, j| r.force[j]),
            lambda: per(&|r, j| r.lambda[j]),
            coriolis: std::array::from_fn(|l| rings[l].coriolis),
            h: std::array::from_fn(|l| step(&rings[l], plan)),
        }
    }
}

/// `ring_rhs` for every lane. Keep in sync with `ring_rhs` in src/model/ring.rs.
#[inline(always)]
fn rhs(p: &LaneParams, s: &[Lane], drive: f64, ds: &mut [Lane]) {
    let n = p.n;
    for j in 0..n {
        let next = if j + 1 == n { 0 } else { j + 1 };
        let prev = if j == 0 { n - 1 } else { j - 1 };
        let (x, vx, y, vy) = (&s[j], &s[n + j], &s[2 * n + j], &s[3 * n + j]);
        let (xn, xp) = (&s[next], &s[prev]);
        let (mut ax, mut ay) = (ZERO, ZERO);
        for l in 0..LANES {
            let stencil = match p.coupling {
                Coupling::Bidirectional => xn[l] - x[l] - x[l] + xp[l],
                Coupling::Unidirectional => xp[l] - x[l],
            };
            ax[l] = p.force[j][l] * drive
                - p.damping[j][l] * vx[l]
                - p.stiffness[j][l] * x[l]
                - p.cubic[j][l] * x[l] * x[l] * x[l]
                + p.coriolis[l] * vy[l]
                + p.lambda[j][l] * stencil;
            ay[l] = -p.damping[j][l] * vy[l]
                - p.stiffness[j][l] * y[l]
                - p.cubic[j][l] * y[l] * y[l] * y[l]
                - p.coriolis[l] * vx[l];
        }
        ds[j] = *vx;
        ds[n + j] = ax;
        ds[2 * n + j] = *vy;
        ds[3 * n + j] = ay;
    }
}

/// One RK4 step of every lane. Keep in sync with `Rk4::step` in src/model/rk4.rs.
struct Stepper {
    k1: Vec<Lane>,
    k2: Vec<Lane>,
    k3: Vec<Lane>,
    k4: Vec<Lane>,
    tmp: Vec<Lane>,
    half: Lane,
    sixth: Lane,
}

impl Stepper {
    fn new(p: &LaneParams) -> Stepper {
        let z = vec![ZERO; 4 * p.n];
        Stepper {
            k1: z.clone(),
            k2: z.clone(),
            k3: z.clone(),
            k4: z.clone(),
            tmp: z,
            half: p.h.map(|h| h * 0.5),
            sixth: p.h.map(|h| h / 6.0),
        }
    }

    #[inline(always)]
    fn step(&mut self, p: &LaneParams, s: &mut [Lane], drive: [f64; 3]) {
        let (half, sixth, h) = (self.half, self.sixth, p.h);
        rhs(p, s, drive[0], &mut self.k1);
        for (t, (a, k)) in self.tmp.iter_mut().zip(s.iter().zip(&self.k1)) {
            for l in 0..LANES {
                t[l] = a[l] + half[l] * k[l];
            }
        }
        rhs(p, &self.tmp, drive[1], &mut self.k2);
        for (t, (a, k)) in self.tmp.iter_mut().zip(s.iter().zip(&self.k2)) {
            for l in 0..LANES {
                t[l] = a[l] + half[l] * k[l];
            }
        }
        rhs(p, &self.tmp, drive[1], &mut self.k3);
        for (t, (a, k)) in self.tmp.iter_mut().zip(s.iter().zip(&self.k3)) {
            for l in 0..LANES {
                t[l] = a[l] + h[l] * k[l];
            }
        }
        rhs(p, &self.tmp, drive[2], &mut self.k4);
        for i in 0..s.len() {
            let (k1, k2, k3, k4) = (&self.k1[i], &self.k2[i], &self.k3[i], &self.k4[i]);
            for l in 0..LANES {
                s[i][l] += sixth[l] * (k1[l] + 2.0 * (k2[l] + k3[l]) + k4[l]);
            }
        }
    }
}

/// Running sums of every lane, laid out like [`Sums`]. Keep in sync with `Sums::add`.
struct LaneSums {
    n: usize,
    count: u64,
    /// x, x2, x_sin, x_cos, y_sin, y_cos (N each), then diff2 per pair.
    v: Vec<Lane>,
}

impl LaneSums {
    fn new(n: usize) -> LaneSums {
        LaneSums { n, count: 0, v: vec![ZERO; 6 * n + n * (n - 1) / 2] }
    }

    #[inline(always)]
    fn add(&mut self, s: &[Lane], sin: f64, cos: f64) {
        let n = self.n;
        self.count += 1;
        for j in 0..n {
            let (x, y) = (&s[j], &s[2 * n + j]);
            for l in 0..LANES {
                self.v[j][l] += x[l];
                self.v[n + j][l] += x[l] * x[l];
                self.v[2 * n + j][l] += x[l] * sin;
                self.v[3 * n + j][l] += x[l] * cos;
                self.v[4 * n + j][l] += y[l] * sin;
                self.v[5 * n + j][l] += y[l] * cos;
            }
        }
        let mut p = 6 * n;
        for j in 0..n {
            for k in j + 1..n {
                for l in 0..LANES {
                    let d = s[j][l] - s[k][l];
                    self.v[p][l] += d * d;
                }
                p += 1;
            }
        }
    }

    /// The sums of lane `l`.
    fn lane(&self, l: usize) -> Sums {
        let n = self.n;
        let field = |f: usize| (0..n).map(|j| self.v[f * n + j][l]).collect::<Vec<f64>>();
        Sums {
            n,
            count: self.count,
            x: field(0),
            x2: field(1),
            x_sin: field(2),
            x_cos: field(3),
            y_sin: field(4),
            y_cos: field(5),
            diff2: self.v[6 * n..].iter().map(|d| d[l]).collect(),
        }
    }
}

/// Lanes whose state left the bound or stopped being finite; such a lane is frozen at zero
/// (its row reports `diverged`), so that it cannot slow the others with NaN arithmetic.
fn check(s: &mut [Lane], diverged: &mut [bool; LANES]) {
    for l in 0..LANES {
        if !diverged[l] && s.iter().any(|v| !v[l].is_finite() || v[l].abs() > DIVERGENCE_BOUND) {
            diverged[l] = true;
            s.iter_mut().for_each(|v| v[l] = 0.0);
        }
    }
}

/// Integrate up to [`LANES`] rings of the same size and topology from their dimensionless
/// initial states; returns one [`Observables`] per model.
pub fn integrate_lanes(
    models: &[Physical],
    plan: &Integration,
    states: &[Vec<f64>],
) -> Vec<Observables> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { integrate_avx512(models, plan, states) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { integrate_avx2(models, plan, states) };
        }
    }
    integrate_generic(models, plan, states)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn integrate_avx512(
    models: &[Physical],
    plan: &Integration,
    states: &[Vec<f64>],
) -> Vec<Observables> {
    integrate_generic(models, plan, states)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn integrate_avx2(
    models: &[Physical],
    plan: &Integration,
    states: &[Vec<f64>],
) -> Vec<Observables> {
    integrate_generic(models, plan, states)
}

/// The kernel itself, inlined into each target-feature variant above.
#[inline(always)]
fn integrate_generic(
    models: &[Physical],
    plan: &Integration,
    states: &[Vec<f64>],
) -> Vec<Observables> {
    let used = models.len();
    assert!((1..=LANES).contains(&used) && states.len() == used);
    // Unused lanes repeat the last ring; their results are dropped.
    let lane_models: Vec<Physical> = (0..LANES).map(|l| models[l.min(used - 1)].clone()).collect();
    let p = LaneParams::new(&lane_models, plan);
    let n = p.n;
    let mut s: Vec<Lane> =
        (0..4 * n).map(|i| std::array::from_fn(|l| states[l.min(used - 1)][i])).collect();
    let mut stepper = Stepper::new(&p);
    let period = plan.steps_per_period as u64;
    let drive = DriveTable::<f64>::new(period as usize);
    let lock_in: Vec<(f64, f64)> = (0..period)
        .map(|k| {
            let th = 2.0 * std::f64::consts::PI * k as f64 / period as f64;
            (th.sin(), th.cos())
        })
        .collect();
    let mut diverged = [false; LANES];
    let mut k: u64 = 0;
    for _ in 0..plan.transient_periods {
        for _ in 0..period {
            stepper.step(&p, &mut s, drive.at_step(k));
            k += 1;
        }
        check(&mut s, &mut diverged);
    }
    let first_half = plan.measure_periods / 2;
    let mut halves = [LaneSums::new(n), LaneSums::new(n)];
    for m in 0..plan.measure_periods {
        let sums = &mut halves[usize::from(m >= first_half)];
        for i in 0..period as usize {
            let (sin, cos) = lock_in[i];
            sums.add(&s, sin, cos);
            stepper.step(&p, &mut s, drive.at_step(k));
            k += 1;
        }
        check(&mut s, &mut diverged);
    }
    (0..used)
        .map(|l| {
            if diverged[l] {
                observables::diverged(n)
            } else {
                observables::finish(&halves[0].lane(l), &halves[1].lane(l), &models[l].scales())
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::{initial_state, integrate};

    /// Each lane is the scalar reference bit for bit, including a partly filled call, a
    /// diverging lane among healthy ones and a unidirectional ring.
    #[test]
    fn lanes_equal_the_scalar_reference_exactly() {
        let plan =
            Integration { transient_periods: 30, measure_periods: 6, ..Integration::default() };
        for (coupling, lambdas) in [
            (Coupling::Bidirectional, vec![-0.9, -0.884, -0.883, 0.5, -0.7, -0.1, 0.2, -0.3]),
            (Coupling::Unidirectional, vec![0.01, -0.5, 0.3]),
        ] {
            let mut models: Vec<Physical> = lambdas
                .iter()
                .map(|&lambda| Physical { n: 4, lambda, coupling, ..Physical::default() })
                .collect();
            models[1].a_d = 3e-2;
            models[1].cubic = -2000.0;
            models[2].masses = Some(vec![0.9e-9, 1e-9, 1.1e-9, 1e-9]);
            let states: Vec<Vec<f64>> =
                models.iter().map(|m| initial_state(m, &plan, None)).collect();
            let lanes = integrate_lanes(&models, &plan, &states);
            for (i, m) in models.iter().enumerate() {
                let scalar = integrate::<f64>(m, &plan, &states[i]);
                if scalar.status == observables::Status::Diverged {
                    assert_eq!(lanes[i].status, scalar.status);
                } else {
                    assert_eq!(lanes[i], scalar, "{coupling:?} lane {i}");
                }
            }
            if coupling == Coupling::Bidirectional {
                assert_eq!(lanes[1].status, observables::Status::Diverged);
            }
        }
    }
}
