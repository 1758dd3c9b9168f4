#!/usr/bin/env python3
"""What a user would write instead of gyroscan: RK4 over a batch of rings of N gyroscopes,
vectorized over the rings with numpy, in float32 and float64. Prints ring-steps per second.

Not part of CI. Run: python3 benches/numpy_baseline.py [--rings 4096] [--periods 20] [--n 3]
Same dimensionless equations as src/physics/model (see README), same default parameters, bidirectional
ring, drive from a table indexed by the step number.
"""
import argparse
import math
import time

import numpy as np


def run(rings, periods, n, dtype, steps_per_period=64):
    m, c, kappa, mu = 1.0e-9, 5.1472e-7, 2.6494, 2.933
    wd, ad, omega = 5.165e4, 1.0e-3, 308.0
    w0 = math.sqrt(kappa / m)
    length = ad / (c * w0)
    gam = dtype(c / (m * w0))
    k = dtype(kappa / (m * w0 * w0))
    beta = dtype(mu * length * length / (m * w0 * w0))
    f = dtype(ad / (m * length * w0 * w0))
    g = dtype(2.0 * omega / w0)
    # Structure of arrays: axis 0 the gyroscope, axis 1 the ring (what vectorizes).
    lam = (np.linspace(-0.90, -0.86, rings) / (m * w0 * w0)).astype(dtype)[None, :]
    h = dtype(2.0 * math.pi / (wd / w0 * steps_per_period))
    table = np.sin(np.pi * np.arange(2 * steps_per_period + 1) / steps_per_period).astype(dtype)
    nxt = np.roll(np.arange(n), -1)
    prv = np.roll(np.arange(n), 1)

    def rhs(s, d):
        x, vx, y, vy = s
        out = np.empty_like(s)
        out[0] = vx
        out[2] = vy
        out[1] = f * d - gam * vx - (k + beta * x * x) * x + g * vy + lam * (x[nxt] - 2 * x + x[prv])
        out[3] = -gam * vy - (k + beta * y * y) * y - g * vx
        return out

    rng = np.random.default_rng(1)
    s = np.zeros((4, n, rings), dtype)
    s[0] = 1e-4 * rng.uniform(-1, 1, (n, rings))
    start = time.perf_counter()
    for step in range(periods * steps_per_period):
        i = step % steps_per_period
        d0, d1, d2 = table[2 * i], table[2 * i + 1], table[2 * i + 2]
        k1 = rhs(s, d0)
        k2 = rhs(s + (h / 2) * k1, d1)
        k3 = rhs(s + (h / 2) * k2, d1)
        k4 = rhs(s + h * k3, d2)
        s = s + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
    secs = time.perf_counter() - start
    return rings * periods * steps_per_period / secs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", type=int, default=4096)
    ap.add_argument("--periods", type=int, default=20)
    ap.add_argument("--n", type=int, default=3)
    a = ap.parse_args()
    for dtype in (np.float32, np.float64):
        rate = run(a.rings, a.periods, a.n, dtype)
        print(f"numpy {dtype.__name__}: N = {a.n}, {a.rings} rings: {rate:.3e} ring-steps/s")


if __name__ == "__main__":
    main()
