//! Right-hand side of the dimensionless ring (see [`RingParams`]).
//!
//! The state of a ring of N gyroscopes is one slice of length 4N laid out as
//! `[X_1..X_N, X'_1..X'_N, Y_1..Y_N, Y'_1..Y'_N]`.

use super::params::{Coupling, RingParams};
use super::real::Real;

/// Offsets of the four blocks of a ring state of size N.
#[inline(always)]
pub fn blocks(n: usize) -> (usize, usize, usize, usize) {
    (0, n, 2 * n, 3 * n)
}

/// `ds = f(s)` for a drive value `drive = sin(ν τ)` at the time of `s` and the sense-axis
/// forcing `noise[j]` = q_j z_j there (an empty slice without noise).
// Keep in sync with `ring_rhs` in shaders/ring.wgsl.
#[inline]
pub fn ring_rhs<T: Real>(p: &RingParams<T>, s: &[T], drive: T, noise: &[T], ds: &mut [T]) {
    let n = p.n;
    let (ix, ivx, iy, ivy) = blocks(n);
    for j in 0..n {
        let x = s[ix + j];
        let vx = s[ivx + j];
        let y = s[iy + j];
        let vy = s[ivy + j];
        let prev = s[ix + (j + n - 1) % n];
        let stencil = match p.coupling {
            Coupling::Bidirectional => s[ix + (j + 1) % n] - x - x + prev,
            Coupling::Unidirectional => prev - x,
        };
        let ax =
            p.force[j] * drive - p.damping[j] * vx - p.stiffness[j] * x - p.cubic[j] * x * x * x
                + p.coriolis * vy
                + p.lambda[j] * stencil;
        let mut ay =
            -p.damping[j] * vy - p.stiffness[j] * y - p.cubic[j] * y * y * y - p.coriolis * vx;
        if !noise.is_empty() {
            ay += noise[j];
        }
        ds[ix + j] = vx;
        ds[ivx + j] = ax;
        ds[iy + j] = vy;
        ds[ivy + j] = ay;
    }
}

/// `dv = J(s) v`: the right-hand side linearized about the state `s` (the drive drops out),
/// for the variational equations of the Floquet analysis.
// Keep in sync with `ring_rhs` above.
#[inline]
pub fn ring_jvp<T: Real>(p: &RingParams<T>, s: &[T], v: &[T], dv: &mut [T]) {
    let n = p.n;
    let (ix, ivx, iy, ivy) = blocks(n);
    let three = T::from_f64(3.0);
    for j in 0..n {
        let (x, y) = (s[ix + j], s[iy + j]);
        let (dx, dvx, dy, dvy) = (v[ix + j], v[ivx + j], v[iy + j], v[ivy + j]);
        let prev = v[ix + (j + n - 1) % n];
        let stencil = match p.coupling {
            Coupling::Bidirectional => v[ix + (j + 1) % n] - dx - dx + prev,
            Coupling::Unidirectional => prev - dx,
        };
        let dax = -p.damping[j] * dvx - p.stiffness[j] * dx - three * p.cubic[j] * x * x * dx
            + p.coriolis * dvy
            + p.lambda[j] * stencil;
        let day = -p.damping[j] * dvy
            - p.stiffness[j] * dy
            - three * p.cubic[j] * y * y * dy
            - p.coriolis * dvx;
        dv[ix + j] = dvx;
        dv[ivx + j] = dax;
        dv[iy + j] = dvy;
        dv[ivy + j] = day;
    }
}
