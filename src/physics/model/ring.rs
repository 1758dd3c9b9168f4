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
    let (x, rest) = s[..4 * n].split_at(n);
    let (vx, rest) = rest.split_at(n);
    let (y, vy) = rest.split_at(n);
    let (dx, rest) = ds[..4 * n].split_at_mut(n);
    let (dvx, rest) = rest.split_at_mut(n);
    let (dy, dvy) = rest.split_at_mut(n);
    // Gyroscope j between its neighbours x[j − 1] and x[j + 1] around the ring; the two ends
    // are taken apart from the others so that no index wraps around (a `%` per gyroscope, a
    // division, made large rings 1.6 times slower).
    let (force, damping, stiffness) = (&p.force[..n], &p.damping[..n], &p.stiffness[..n]);
    let (cubic, lambda) = (&p.cubic[..n], &p.lambda[..n]);
    let (coupling, coriolis) = (p.coupling, p.coriolis);
    let noise = if noise.is_empty() { None } else { Some(&noise[..n]) };
    // Gyroscope j, its neighbours' drive displacements `prev` (j − 1) and `next` (j + 1).
    macro_rules! gyroscope {
        ($j:expr, $prev:expr, $next:expr) => {{
            let (j, prev, next) = ($j, $prev, $next);
            let (xj, vxj, yj, vyj) = (x[j], vx[j], y[j], vy[j]);
            let stencil = match coupling {
                Coupling::Bidirectional => next - xj - xj + prev,
                Coupling::Unidirectional => prev - xj,
            };
            dvx[j] =
                force[j] * drive - damping[j] * vxj - stiffness[j] * xj - cubic[j] * xj * xj * xj
                    + coriolis * vyj
                    + lambda[j] * stencil;
            let ay =
                -damping[j] * vyj - stiffness[j] * yj - cubic[j] * yj * yj * yj - coriolis * vxj;
            dvy[j] = match noise {
                None => ay,
                Some(w) => ay + w[j],
            };
        }};
    }
    gyroscope!(0, x[n - 1], x[1 % n]);
    for j in 1..n - 1 {
        gyroscope!(j, x[j - 1], x[j + 1]);
    }
    gyroscope!(n - 1, x[n - 2], x[0]);
    dx.copy_from_slice(vx);
    dy.copy_from_slice(vy);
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
