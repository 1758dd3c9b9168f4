//! The variational equations of one ring, [`COLUMNS`] columns of the flow Jacobian at a time
//! (for odd N the last four in a block of four, so that none is padding): the columns share
//! the orbit, so the loops over columns are innermost and LLVM vectorizes them (AVX-512 or AVX2
//! chosen at run time), as the lane kernel does with rings (src/engine/backend/lanes/).
//!
//! Every column performs exactly the operations of [`crate::physics::model::ring::ring_jvp`] and of the
//! RK4 step of the column loop it replaced, in the same order, so the Jacobian is the one
//! column by column integration gives, bit for bit (a test checks this).

use std::ops::Range;

use nalgebra::DMatrix;

#[cfg(test)]
use crate::physics::model::ring::ring_jvp;
use crate::physics::model::ring::ring_rhs;
use crate::physics::model::{Coupling, DriveTable, RingParams};

/// Columns of the Jacobian stepped together: one AVX-512 register of f64.
pub const COLUMNS: usize = 8;
/// The width of the last block where 4N is not a multiple of [`COLUMNS`] (odd N): half of one,
/// so that no column is padding.
const TAIL: usize = 4;

/// `dv = J(s) v` for the W columns of `v` (`v[i][c]`: component i of column c), each
/// column as [`crate::physics::model::ring::ring_jvp`] computes it. Keep in sync with `ring_jvp` in
/// src/physics/model/ring.rs.
#[inline(always)]
fn jvp<const N: usize, const W: usize>(
    p: &RingParams<f64>,
    s: &[f64],
    v: &[[f64; W]],
    dv: &mut [[f64; W]],
) {
    let n = ring_size::<N>(p);
    let three = 3.0;
    // The four blocks of the state, of the columns and of their derivatives, each of length n
    // (so that no index needs a bound check or a modulo).
    let (x, rest) = s[..4 * n].split_at(n);
    let y = &rest[n..2 * n];
    let (vx, rest) = v[..4 * n].split_at(n);
    let (vvx, rest) = rest.split_at(n);
    let (vy, vvy) = rest.split_at(n);
    let (dx, rest) = dv[..4 * n].split_at_mut(n);
    let (dvx, rest) = rest.split_at_mut(n);
    let (dy, dvy) = rest.split_at_mut(n);
    dx.copy_from_slice(vvx);
    dy.copy_from_slice(vvy);
    for j in 0..n {
        // ring_jvp's `three * cubic * x * x * dx`, its first three factors (the same for every
        // column) taken first, as its left-to-right products do.
        let (cx, cy) = (three * p.cubic[j] * x[j] * x[j], three * p.cubic[j] * y[j] * y[j]);
        let (damping, stiffness, lambda, coriolis) =
            (p.damping[j], p.stiffness[j], p.lambda[j], p.coriolis);
        let prev = if j == 0 { n - 1 } else { j - 1 };
        let next = if j + 1 == n { 0 } else { j + 1 };
        // Whole blocks loaded, computed and stored (element by element stores into `dv`
        // between loads of `v` kept LLVM from vectorizing across the columns).
        let (ex, evx, ey, evy) = (vx[j], vvx[j], vy[j], vvy[j]);
        let (vp, vn) = (vx[prev], vx[next]);
        let stencil: [f64; W] = match p.coupling {
            Coupling::Bidirectional => std::array::from_fn(|c| vn[c] - ex[c] - ex[c] + vp[c]),
            Coupling::Unidirectional => std::array::from_fn(|c| vp[c] - ex[c]),
        };
        dvx[j] = std::array::from_fn(|c| {
            -damping * evx[c] - stiffness * ex[c] - cx * ex[c]
                + coriolis * evy[c]
                + lambda * stencil[c]
        });
        dvy[j] = std::array::from_fn(|c| {
            -damping * evy[c] - stiffness * ey[c] - cy * ey[c] - coriolis * evx[c]
        });
    }
}

/// a + t b, element by element: the blocks taken as flat arrays of f64 (row after row), which
/// LLVM vectorizes as they lie in memory. (Loops over rows of W columns, each row's index
/// opaque so that LLVM would not vectorize them over rows with gathers, kept a bound check
/// per row and array.)
#[inline(always)]
fn axpy<const W: usize>(a: &[[f64; W]], t: f64, b: &[[f64; W]], out: &mut [[f64; W]]) {
    let (a, b, out) = (a.as_flattened(), b.as_flattened(), out.as_flattened_mut());
    for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
        *o = a + t * b;
    }
}

/// Columns `first..first + W` of V (`v[i][c]`: component i of column first + c), with the
/// scratch space of their RK4 step.
struct Block<const W: usize> {
    first: usize,
    v: Vec<[f64; W]>,
    k: [Vec<[f64; W]>; 4],
    tmp: Vec<[f64; W]>,
}

impl<const W: usize> Block<W> {
    /// The columns `first..first + W` of the identity of size `dim`.
    fn identity(first: usize, dim: usize) -> Self {
        let zero = vec![[0.0; W]; dim];
        Block {
            first,
            v: (0..dim)
                .map(|i| std::array::from_fn(|c| if first + c == i { 1.0 } else { 0.0 }))
                .collect(),
            k: std::array::from_fn(|_| zero.clone()),
            tmp: zero,
        }
    }

    /// Put these columns into `m`.
    fn write(&self, m: &mut DMatrix<f64>) {
        for (i, row) in self.v.iter().enumerate() {
            for (c, &x) in row.iter().enumerate() {
                m[(i, self.first + c)] = x;
            }
        }
    }

    /// The orbit's RK4 step from `stages` (its four stage states) linearized, for these columns.
    #[inline(always)]
    fn step<const N: usize>(&mut self, ring: &RingParams<f64>, stages: &[Vec<f64>; 4], h: f64) {
        let (half, sixth) = (0.5 * h, h / 6.0);
        let [c1, c2, c3, c4] = &mut self.k;
        let (v, tmp) = (&mut self.v, &mut self.tmp);
        jvp::<N, W>(ring, &stages[0], v, c1);
        axpy(v, half, c1, tmp);
        jvp::<N, W>(ring, &stages[1], tmp, c2);
        axpy(v, half, c2, tmp);
        jvp::<N, W>(ring, &stages[2], tmp, c3);
        axpy(v, h, c3, tmp);
        jvp::<N, W>(ring, &stages[3], tmp, c4);
        // Flat, as in `axpy` (each a + sixth (k1 + 2 (k2 + k3) + k4)).
        let (k1, k2, k3) = (c1.as_flattened(), c2.as_flattened(), c3.as_flattened());
        let k = k1.iter().zip(k2).zip(k3).zip(c4.as_flattened());
        for (a, (((&k1, &k2), &k3), &k4)) in v.as_flattened_mut().iter_mut().zip(k) {
            *a += sixth * (k1 + 2.0 * (k2 + k3) + k4);
        }
    }
}

/// The RK4 flow over `steps` (counted from a period start) from `state` and its Jacobian;
/// see [`super::flow_map`]. Rings of N = 2 … 8 have the loops over gyroscopes of a kernel
/// compiled for their size, others one for any size.
pub fn flow_map(
    ring: &RingParams<f64>,
    h: f64,
    steps_per_period: usize,
    state: &[f64],
    steps: Range<u64>,
) -> (Vec<f64>, DMatrix<f64>) {
    macro_rules! sized {
        ($($n:literal)*) => {
            match ring.n {
                $($n => flow_map_of::<$n>(ring, h, steps_per_period, state, steps),)*
                _ => flow_map_of::<0>(ring, h, steps_per_period, state, steps),
            }
        };
    }
    sized!(2 3 4 5 6 7 8)
}

crate::physics::simd::by_cpu_features! {
    /// [`flow_map`] for rings of N (0: of any size).
    fn flow_map_of<const N: usize>(
        ring: &RingParams<f64>,
        h: f64,
        steps_per_period: usize,
        state: &[f64],
        steps: Range<u64>,
    ) -> (Vec<f64>, DMatrix<f64>) => flow_map_generic
}

/// The ring size: `N`, a constant of the compiled kernel, or (N = 0) the ring's own.
#[inline(always)]
fn ring_size<const N: usize>(p: &RingParams<f64>) -> usize {
    if N == 0 {
        p.n
    } else {
        debug_assert_eq!(p.n, N);
        N
    }
}

/// The orbit's RK4 step (its four stage states kept), then the same step linearized for every
/// block of columns of V. Keep in sync with `Rk4::step` in src/physics/model/rk4.rs.
#[inline(always)]
fn flow_map_generic<const N: usize>(
    ring: &RingParams<f64>,
    h: f64,
    steps_per_period: usize,
    state: &[f64],
    steps: Range<u64>,
) -> (Vec<f64>, DMatrix<f64>) {
    let dim = 4 * ring_size::<N>(ring);
    let drive = DriveTable::<f64>::new(steps_per_period);
    // V = identity: blocks of COLUMNS columns, and the last TAIL columns in a block of their
    // own where 4N is no multiple of COLUMNS.
    let mut full: Vec<Block<COLUMNS>> =
        (0..dim / COLUMNS).map(|b| Block::identity(b * COLUMNS, dim)).collect();
    let mut tail: Option<Block<TAIL>> =
        (!dim.is_multiple_of(COLUMNS)).then(|| Block::identity(dim - TAIL, dim));
    // The orbit's stage states, the first its state, each written where it is computed (copies
    // of them were calls to memcpy); the tangent step reads them before the state moves on.
    let mut stages = [state.to_vec(), vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]];
    let mut k: [Vec<f64>; 4] = std::array::from_fn(|_| vec![0.0; dim]);
    for step in steps {
        let d = drive.at_step(step);
        let [s, s2, s3, s4] = &mut stages;
        let [k1, k2, k3, k4] = &mut k;
        let (s, s2, s3, s4) = (&s[..dim], &mut s2[..dim], &mut s3[..dim], &mut s4[..dim]);
        let (k1, k2, k3, k4) = (&mut k1[..dim], &mut k2[..dim], &mut k3[..dim], &mut k4[..dim]);
        ring_rhs(ring, s, d[0], &[], k1);
        for i in 0..dim {
            s2[i] = s[i] + 0.5 * h * k1[i];
        }
        ring_rhs(ring, s2, d[1], &[], k2);
        for i in 0..dim {
            s3[i] = s[i] + 0.5 * h * k2[i];
        }
        ring_rhs(ring, s3, d[1], &[], k3);
        for i in 0..dim {
            s4[i] = s[i] + h * k3[i];
        }
        ring_rhs(ring, s4, d[2], &[], k4);
        for b in full.iter_mut() {
            b.step::<N>(ring, &stages, h);
        }
        if let Some(b) = tail.as_mut() {
            b.step::<N>(ring, &stages, h);
        }
        let [k1, k2, k3, k4] = &k;
        let (k1, k2, k3, k4) = (&k1[..dim], &k2[..dim], &k3[..dim], &k4[..dim]);
        let s = &mut stages[0][..dim];
        for i in 0..dim {
            s[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
    }
    let mut m = DMatrix::zeros(dim, dim);
    full.iter().for_each(|b| b.write(&mut m));
    tail.iter().for_each(|b| b.write(&mut m));
    let [s, ..] = stages;
    (s, m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::model::Physical;
    use crate::physics::plan::{initial_state, step, Plan};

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
        let mut rk4 = crate::physics::model::Rk4::new(dim);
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
    /// columns fill blocks exactly (N = 2, 4) or not (N = 3, 5), a size past the kernels
    /// compiled per size (N = 9, the kernel for any size), both couplings, mass mismatch, a
    /// window starting mid-period.
    #[test]
    fn blocks_equal_the_column_loop_exactly() {
        let plan = Plan::default();
        for (n, coupling) in [
            (2, Coupling::Bidirectional),
            (3, Coupling::Bidirectional),
            (4, Coupling::Unidirectional),
            (5, Coupling::Bidirectional),
            (9, Coupling::Unidirectional),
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
                assert_eq!(end, crate::physics::floquet::flow(&p, &plan, &s0, steps));
            }
        }
    }
}
