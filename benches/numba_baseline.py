#!/usr/bin/env python3
"""What a careful Python user writes after numpy: the same RK4 ring as benches/numpy_baseline.py,
compiled with numba (`@njit(parallel=True)`, `prange` over the rings, the N = 3 ring written out
in scalar locals, the drive from a table indexed by the step number), float64, with and without
`fastmath=True`. Prints ring-steps per second.

Not part of CI; numba comes from the Python registry (`pip install numba`), optional like
numpy. Run: python3 benches/numba_baseline.py [--rings 4096] [--periods 100] [--threads T]
The first call of each kernel compiles it; that call is not timed.
"""
import argparse
import math
import time

import numpy as np

try:
    import numba
    from numba import njit, prange
except ImportError:  # pragma: no cover - optional
    raise SystemExit("numba is not installed: pip install numba")


def kernel(fastmath):
    @njit(fastmath=fastmath, inline="always")
    def rhs(x0, x1, x2, v0, v1, v2, y0, y1, y2, w0, w1, w2, d, la, f, gam, k, beta, g):
        """The accelerations of the three gyroscopes (drive then sense axis)."""
        a0 = f * d - gam * v0 - (k + beta * x0 * x0) * x0 + g * w0 + la * (x1 - 2 * x0 + x2)
        a1 = f * d - gam * v1 - (k + beta * x1 * x1) * x1 + g * w1 + la * (x2 - 2 * x1 + x0)
        a2 = f * d - gam * v2 - (k + beta * x2 * x2) * x2 + g * w2 + la * (x0 - 2 * x2 + x1)
        b0 = -gam * w0 - (k + beta * y0 * y0) * y0 - g * v0
        b1 = -gam * w1 - (k + beta * y1 * y1) * y1 - g * v1
        b2 = -gam * w2 - (k + beta * y2 * y2) * y2 - g * v2
        return a0, a1, a2, b0, b1, b2

    @njit(parallel=True, fastmath=fastmath)
    def run(state, lam, table, h, steps, spp, f, gam, k, beta, g):
        rings = state.shape[0]
        hh, h6 = 0.5 * h, h / 6.0
        for r in prange(rings):
            x0, x1, x2 = state[r, 0], state[r, 1], state[r, 2]
            v0, v1, v2 = state[r, 3], state[r, 4], state[r, 5]
            y0, y1, y2 = state[r, 6], state[r, 7], state[r, 8]
            w0, w1, w2 = state[r, 9], state[r, 10], state[r, 11]
            la = lam[r]
            for step in range(steps):
                i = step % spp
                d0, d1, d2 = table[2 * i], table[2 * i + 1], table[2 * i + 2]
                # Stage 1 (its velocities are the state's own).
                a0, a1, a2, b0, b1, b2 = rhs(x0, x1, x2, v0, v1, v2, y0, y1, y2, w0, w1, w2, d0, la, f, gam, k, beta, g)
                # Stage 2.
                px0, px1, px2 = x0 + hh * v0, x1 + hh * v1, x2 + hh * v2
                pv0, pv1, pv2 = v0 + hh * a0, v1 + hh * a1, v2 + hh * a2
                py0, py1, py2 = y0 + hh * w0, y1 + hh * w1, y2 + hh * w2
                pw0, pw1, pw2 = w0 + hh * b0, w1 + hh * b1, w2 + hh * b2
                c0, c1, c2, e0, e1, e2 = rhs(px0, px1, px2, pv0, pv1, pv2, py0, py1, py2, pw0, pw1, pw2, d1, la, f, gam, k, beta, g)
                # Stage 3.
                qx0, qx1, qx2 = x0 + hh * pv0, x1 + hh * pv1, x2 + hh * pv2
                qv0, qv1, qv2 = v0 + hh * c0, v1 + hh * c1, v2 + hh * c2
                qy0, qy1, qy2 = y0 + hh * pw0, y1 + hh * pw1, y2 + hh * pw2
                qw0, qw1, qw2 = w0 + hh * e0, w1 + hh * e1, w2 + hh * e2
                g0, g1, g2, j0, j1, j2 = rhs(qx0, qx1, qx2, qv0, qv1, qv2, qy0, qy1, qy2, qw0, qw1, qw2, d1, la, f, gam, k, beta, g)
                # Stage 4.
                rx0, rx1, rx2 = x0 + h * qv0, x1 + h * qv1, x2 + h * qv2
                rv0, rv1, rv2 = v0 + h * g0, v1 + h * g1, v2 + h * g2
                ry0, ry1, ry2 = y0 + h * qw0, y1 + h * qw1, y2 + h * qw2
                rw0, rw1, rw2 = w0 + h * j0, w1 + h * j1, w2 + h * j2
                m0, m1, m2, n0, n1, n2 = rhs(rx0, rx1, rx2, rv0, rv1, rv2, ry0, ry1, ry2, rw0, rw1, rw2, d2, la, f, gam, k, beta, g)
                x0 += h6 * (v0 + 2 * (pv0 + qv0) + rv0)
                x1 += h6 * (v1 + 2 * (pv1 + qv1) + rv1)
                x2 += h6 * (v2 + 2 * (pv2 + qv2) + rv2)
                y0 += h6 * (w0 + 2 * (pw0 + qw0) + rw0)
                y1 += h6 * (w1 + 2 * (pw1 + qw1) + rw1)
                y2 += h6 * (w2 + 2 * (pw2 + qw2) + rw2)
                v0 += h6 * (a0 + 2 * (c0 + g0) + m0)
                v1 += h6 * (a1 + 2 * (c1 + g1) + m1)
                v2 += h6 * (a2 + 2 * (c2 + g2) + m2)
                w0 += h6 * (b0 + 2 * (e0 + j0) + n0)
                w1 += h6 * (b1 + 2 * (e1 + j1) + n1)
                w2 += h6 * (b2 + 2 * (e2 + j2) + n2)
            state[r, 0], state[r, 1], state[r, 2] = x0, x1, x2
            state[r, 3], state[r, 4], state[r, 5] = v0, v1, v2
            state[r, 6], state[r, 7], state[r, 8] = y0, y1, y2
            state[r, 9], state[r, 10], state[r, 11] = w0, w1, w2

    return run


def check(got, state, lam, table, h, spp, f, gam, k, beta, g):
    """The kernel's state after one period against RK4 written with numpy arrays."""

    def rhs(s, d):
        x, v, y, w = s[:, 0:3], s[:, 3:6], s[:, 6:9], s[:, 9:12]
        stencil = np.roll(x, -1, axis=1) - 2 * x + np.roll(x, 1, axis=1)
        a = f * d - gam * v - (k + beta * x * x) * x + g * w + lam[:, None] * stencil
        b = -gam * w - (k + beta * y * y) * y - g * v
        return np.concatenate([v, a, w, b], axis=1)

    s = state.copy()
    for i in range(spp):
        d0, d1, d2 = table[2 * i], table[2 * i + 1], table[2 * i + 2]
        k1 = rhs(s, d0)
        k2 = rhs(s + 0.5 * h * k1, d1)
        k3 = rhs(s + 0.5 * h * k2, d1)
        k4 = rhs(s + h * k3, d2)
        s = s + h / 6.0 * (k1 + 2 * (k2 + k3) + k4)
    err = np.max(np.abs(got - s)) / np.max(np.abs(s))
    if not err < 1e-9:
        raise SystemExit(f"the numba kernel disagrees with numpy RK4 by {err:.1e}: the baseline is wrong")


def rate(rings, periods, fastmath, steps_per_period=64):
    # Table I defaults, dimensionless as in benches/numpy_baseline.py and src/physics/model.
    m, c, kappa, mu = 1.0e-9, 5.1472e-7, 2.6494, 2.933
    wd, ad, omega = 5.165e4, 1.0e-3, 308.0
    w0 = math.sqrt(kappa / m)
    length = ad / (c * w0)
    gam = c / (m * w0)
    k = kappa / (m * w0 * w0)
    beta = mu * length * length / (m * w0 * w0)
    f = ad / (m * length * w0 * w0)
    g = 2.0 * omega / w0
    lam = np.linspace(-0.90, -0.86, rings) / (m * w0 * w0)
    h = 2.0 * math.pi / (wd / w0 * steps_per_period)
    table = np.sin(np.pi * np.arange(2 * steps_per_period + 1) / steps_per_period)
    rng = np.random.default_rng(1)
    state = np.zeros((rings, 12))
    state[:, 0:3] = 1e-4 * rng.uniform(-1, 1, (rings, 3))
    run = kernel(fastmath)
    # The first call compiles; its period is checked against a plain numpy RK4 of the ring.
    first = state.copy()
    run(first, lam, table, h, steps_per_period, steps_per_period, f, gam, k, beta, g)
    check(first, state, lam, table, h, steps_per_period, f, gam, k, beta, g)
    steps = periods * steps_per_period
    start = time.perf_counter()
    run(state, lam, table, h, steps, steps_per_period, f, gam, k, beta, g)
    secs = time.perf_counter() - start
    if not np.all(np.isfinite(state)):
        raise SystemExit("the numba ring diverged: the baseline is wrong")
    return rings * steps / secs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", type=int, default=4096)
    ap.add_argument("--periods", type=int, default=100)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    a = ap.parse_args()
    if a.threads:
        numba.set_num_threads(a.threads)
    for fastmath in (False, True):
        r = rate(a.rings, a.periods, fastmath)
        name = "float64, fastmath" if fastmath else "float64"
        print(f"numba {name}: N = 3, {a.rings} rings, {numba.get_num_threads()} threads: {r:.3e} ring-steps/s")


if __name__ == "__main__":
    main()
