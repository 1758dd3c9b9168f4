//! The variational equations of one ring, [`COLUMNS`] columns of the flow Jacobian at a time:
//! the columns share the orbit, so the loops over columns are innermost and LLVM vectorizes
//! them (AVX-512 or AVX2 chosen at run time), as the lane kernel does with rings
//! (src/backend/lanes/).
//!
//! Every column performs exactly the operations of [`crate::model::ring::ring_jvp`] and of the
//! RK4 step of the column loop it replaced, in the same order, so the Jacobian is the one
//! column by column integration gives, bit for bit (a test checks this).

use std::ops::Range;

use nalgebra::DMatrix;

#[cfg(test)]
use crate::model::ring::ring_jvp;
use crate::model::ring::ring_rhs;
use crate::model::{Coupling, DriveTable, RingParams};

/// Columns of the Jacobian stepped together: one AVX-512 register of f64.
pub const COLUMNS: usize = 8;
type Block = [f64; COLUMNS];
const ZERO: Block = [0.0; COLUMNS];

/// `dv = J(s) v` for the [`COLUMNS`] columns of `v` (`v[i][c]`: component i of column c), each
/// column as [`crate::model::ring::ring_jvp`] computes it. Keep in sync with `ring_jvp` in
/// src/model/ring.rs.
#[inline(always)]
fn jvp(p: &RingParams<f64>, s: &[f64], v: &[Block], dv: &mut [Block]) {
    let n = p.n;
    let (ix, ivx, iy, ivy) = (0, n, 2 * n, 3 * n);
    let three = 3.0;
    for j in 0..n {
        let (x, y) = (s[ix + j], s[iy + j]);
        // ring_jvp's `three * cubic * x * x * dx`, its first three factors (the same for every
        // column) taken first, as its left-to-right products do.
        let (cx, cy) = (three * p.cubic[j] * x * x, three * p.cubic[j] * y * y);
        let (damping, stiffness, lambda, coriolis) =
            (p.damping[j], p.stiffness[j], p.lambda[j], p.coriolis);
        let prev = ix + (j + n - 1) % n;
        let next = ix + (j + 1) % n;
        // Whole blocks loaded, computed and stored (element by element stores into `dv`
        // between loads of `v` kept LLVM from vectorizing across the columns).
        let (dx, dvx, dy, dvy) = (v[ix + j], v[ivx + j], v[iy + j], v[ivy + j]);
        let (vp, vn) = (v[prev], v[next]);
        let dax: Block = std::array::from_fn(|c| {
            let stencil = match p.coupling {
                Coupling::Bidirectional => vn[c] - dx[c] - dx[c] + vp[c],
                Coupling::Unidirectional => vp[c] - dx[c],
            };
            -damping * dvx[c] - stiffness * dx[c] - cx * dx[c]
                + coriolis * dvy[c]
                + lambda * stencil
        });
        let day: Block = std::array::from_fn(|c| {
            -damping * dvy[c] - stiffness * dy[c] - cy * dy[c] - coriolis * dvx[c]
        });
        dv[ix + j] = dvx;
        dv[ivx + j] = dax;
        dv[iy + j] = dvy;
        dv[ivy + j] = day;
    }
}

/// a + t b, column by column.
#[inline(always)]
fn axpy(a: &[Block], t: f64, b: &[Block], out: &mut [Block]) {
    for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
        *o = std::array::from_fn(|c| a[c] + t * b[c]);
    }
}

/// The RK4 flow over `steps` (counted from a period start) from `state` and its Jacobian; see
/// [`super::flow_map`].
pub fn flow_map(
    ring: &RingParams<f64>,
    h: f64,
    steps_per_period: usize,
    state: &[f64],
    steps: Range<u64>,
) -> (Vec<f64>, DMatrix<f64>) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { flow_map_avx512(ring, h, steps_per_period, state, steps) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { flow_map_avx2(ring, h, steps_per_period, state, steps) };
        }
    }
    flow_map_generic(ring, h, steps_per_period, state, steps)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn flow_map_avx512(
    ring: &RingParams<f64>,
    h: f64,
    steps_per_period: usize,
    state: &[f64],
    steps: Range<u64>,
) -> (Vec<f64>, DMatrix<f64>) {
    flow_map_generic(ring, h, steps_per_period, state, steps)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn flow_map_avx2(
    ring: &RingParams<f64>,
    h: f64,
    steps_per_period: usize,
    state: &[f64],
    steps: Range<u64>,
) -> (Vec<f64>, DMatrix<f64>) {
    flow_map_generic(ring, h, steps_per_period, state, steps)
}

/// The orbit's RK4 step (its four stage states kept), then the same step linearized for every
/// block of columns of V. Keep in sync with `Rk4::step` in src/model/rk4.rs.
#[inline(always)]
fn flow_map_generic(
    ring: &RingParams<f64>,
    h: f64,
    steps_per_period: usize,
    state: &[f64],
    steps: Range<u64>,
) -> (Vec<f64>, DMatrix<f64>) {
    let dim = 4 * ring.n;
    let drive = DriveTable::<f64>::new(steps_per_period);
    let blocks = dim.div_ceil(COLUMNS);
    // V = identity, block b holding the columns b·COLUMNS … (padded with zero columns).
    let mut v: Vec<Vec<Block>> = (0..blocks)
        .map(|b| {
            (0..dim)
                .map(|i| std::array::from_fn(|c| if b * COLUMNS + c == i { 1.0 } else { 0.0 }))
                .collect()
        })
        .collect();
    let mut s = state.to_vec();
    let z = vec![0.0; dim];
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (z.clone(), z.clone(), z.clone(), z.clone(), z);
    let mut stages = [vec![0.0; dim], vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]];
    let zb = vec![ZERO; dim];
    let (mut c1, mut c2, mut c3, mut c4, mut ctmp) =
        (zb.clone(), zb.clone(), zb.clone(), zb.clone(), zb);
    let (half, sixth) = (0.5 * h, h / 6.0);
    for k in steps {
        let d = drive.at_step(k);
        stages[0].copy_from_slice(&s);
        ring_rhs(ring, &stages[0], d[0], &[], &mut k1);
        for i in 0..dim {
            tmp[i] = s[i] + 0.5 * h * k1[i];
        }
        stages[1].copy_from_slice(&tmp);
        ring_rhs(ring, &stages[1], d[1], &[], &mut k2);
        for i in 0..dim {
            tmp[i] = s[i] + 0.5 * h * k2[i];
        }
        stages[2].copy_from_slice(&tmp);
        ring_rhs(ring, &stages[2], d[1], &[], &mut k3);
        for i in 0..dim {
            tmp[i] = s[i] + h * k3[i];
        }
        stages[3].copy_from_slice(&tmp);
        ring_rhs(ring, &stages[3], d[2], &[], &mut k4);
        for i in 0..dim {
            s[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        for vb in v.iter_mut() {
            jvp(ring, &stages[0], vb, &mut c1);
            axpy(vb, half, &c1, &mut ctmp);
            jvp(ring, &stages[1], &ctmp, &mut c2);
            axpy(vb, half, &c2, &mut ctmp);
            jvp(ring, &stages[2], &ctmp, &mut c3);
            axpy(vb, h, &c3, &mut ctmp);
            jvp(ring, &stages[3], &ctmp, &mut c4);
            for i in 0..dim {
                let (a, k1, k2, k3, k4) = (vb[i], c1[i], c2[i], c3[i], c4[i]);
                vb[i] =
                    std::array::from_fn(|c| a[c] + sixth * (k1[c] + 2.0 * (k2[c] + k3[c]) + k4[c]));
            }
        }
    }
    let m = DMatrix::from_fn(dim, dim, |i, col| v[col / COLUMNS][i][col % COLUMNS]);
    (s, m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Physical;
    use crate::plan::{initial_state, step, Plan};

    /// The column loop this module replaced: each column of V stepped on its own with
    /// [`ring_jvp`].
    fn by_columns(
        ring: &RingParams<f64>,
        h: f64,
        spp: usize,
        state: &[f64],
        steps: Range<u64>,
    ) -> DMatrix<f64> {
        let dim = 4 * ring.n;
        let drive = DriveTable::<f64>::new(spp);
        let mut s = state.to_vec();
        let mut v = DMatrix::<f64>::identity(dim, dim);
        let mut rk4 = crate::model::Rk4::new(dim);
        let (mut c1, mut c2, mut c3, mut c4) =
            (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
        for k in steps {
            let d = drive.at_step(k);
            let mut stages = [s.clone(), s.clone(), s.clone(), s.clone()];
            let mut r = vec![0.0; dim];
            ring_rhs(ring, &stages[0], d[0], &[], &mut r);
            stages[1] = (0..dim).map(|i| s[i] + 0.5 * h * r[i]).collect();
            ring_rhs(ring, &stages[1], d[1], &[], &mut r);
            stages[2] = (0..dim).map(|i| s[i] + 0.5 * h * r[i]).collect();
            ring_rhs(ring, &stages[2], d[1], &[], &mut r);
            stages[3] = (0..dim).map(|i| s[i] + h * r[i]).collect();
            for col in 0..dim {
                let vc: Vec<f64> = (0..dim).map(|i| v[(i, col)]).collect();
                ring_jvp(ring, &stages[0], &vc, &mut c1);
                let t: Vec<f64> = (0..dim).map(|i| vc[i] + 0.5 * h * c1[i]).collect();
                ring_jvp(ring, &stages[1], &t, &mut c2);
                let t: Vec<f64> = (0..dim).map(|i| vc[i] + 0.5 * h * c2[i]).collect();
                ring_jvp(ring, &stages[2], &t, &mut c3);
                let t: Vec<f64> = (0..dim).map(|i| vc[i] + h * c3[i]).collect();
                ring_jvp(ring, &stages[3], &t, &mut c4);
                for i in 0..dim {
                    v[(i, col)] = vc[i] + h / 6.0 * (c1[i] + 2.0 * (c2[i] + c3[i]) + c4[i]);
                }
            }
            rk4.step(ring, &mut s, h, d, [&[], &[], &[]]);
        }
        v
    }

    /// Column blocks give the column-by-column Jacobian bit for bit: ring sizes whose 4N
    /// columns fill blocks exactly (N = 2, 4) or not (N = 3, 5), both couplings, mass mismatch,
    /// a window starting mid-period.
    #[test]
    fn blocks_equal_the_column_loop_exactly() {
        let plan = Plan::default();
        for (n, coupling) in [
            (2, Coupling::Bidirectional),
            (3, Coupling::Bidirectional),
            (4, Coupling::Unidirectional),
            (5, Coupling::Bidirectional),
        ] {
            let masses = Some((0..n).map(|j| 1e-9 * (1.0 + 0.03 * j as f64)).collect());
            let p = Physical { n, coupling, lambda: -0.7, masses, ..Physical::default() };
            let ring: RingParams<f64> = p.ring();
            let h = step(&ring, &plan);
            let mut s0 = initial_state(&p, &plan, None);
            s0[0] = 0.4;
            s0[n + 1] = -0.3;
            let spp = plan.steps_per_period as usize;
            for steps in [0..spp as u64, 17..17 + spp as u64 / 2] {
                let (end, m) = flow_map(&ring, h, spp, &s0, steps.clone());
                let reference = by_columns(&ring, h, spp, &s0, steps.clone());
                let bits = |m: &DMatrix<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&m), bits(&reference), "N = {n} {coupling:?} {steps:?}");
                assert_eq!(end, crate::floquet::flow(&p, &plan, &s0, steps));
            }
        }
    }
}
