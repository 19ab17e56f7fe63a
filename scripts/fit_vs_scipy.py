#!/usr/bin/env python3
"""Side-by-side timing of `gpomcp fit` and SciPy on the same 1,500 points.

Writes a synthetic raster (a seeded sum of Gaussian bumps plus noise, float64 .npy),
then fits the same model on the same evenly strided 1,500 cells both ways:
  - `gpomcp fit --data raster.npy --format npy` (analytic gradient, L-BFGS, 4 starts);
  - SciPy L-BFGS-B with numerical (finite-difference) gradients, 3 starts, on the same
    parameterisation θ = [m, ln s, ln l, ln(s_n² − floor)] and the same starts.
Prints both log marginal likelihoods and wall times.

Usage: OPENBLAS_NUM_THREADS=1 python3 scripts/fit_vs_scipy.py BIN [--n 1500] [--out DIR]
(`pip install scipy numpy`; BIN is target/release/gpomcp.) On a shared 2-core machine
OpenBLAS's default threads make SciPy several times slower (BENCHMARKS.md has both).
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.optimize import minimize


def raster(seed=7, rows=80, cols=100):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:rows, 0:cols].astype(float)
    z = np.zeros((rows, cols))
    for _ in range(12):
        cx, cy = rng.uniform(0, cols), rng.uniform(0, rows)
        w = rng.uniform(4, 15)
        z += rng.uniform(-3, 5) * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * w * w))
    return z + 0.05 * rng.standard_normal((rows, cols)) + 10.0


def strided(x, y, m):
    # Exactly the subsample of gpomcp::gp::fit (j = floor(i · n/m)).
    if len(y) <= m:
        return x, y
    stride = len(y) / m
    idx = [int(i * stride) for i in range(m)]
    return x[idx], y[idx]


def nll(theta, d2, y, floor):
    m, s, l = theta[0], np.exp(theta[1]), np.exp(theta[2])
    noise = max(floor, 1e-8 * s * 1.0001) + np.exp(theta[3])
    k = s * np.exp(-0.5 * d2 / (l * l))
    k[np.diag_indices_from(k)] += noise
    try:
        c, low = cho_factor(k, lower=True)
    except np.linalg.LinAlgError:
        return 1e300
    r = y - m
    a = cho_solve((c, low), r)
    return 0.5 * r @ a + np.log(np.diag(c)).sum() + 0.5 * len(y) * np.log(2 * np.pi)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bin")
    ap.add_argument("--n", type=int, default=1500)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    out = a.out or tempfile.mkdtemp()
    os.makedirs(out, exist_ok=True)
    z = raster()
    path = os.path.join(out, "raster.npy")
    np.save(path, z)
    rows, cols = z.shape
    yy, xx = np.mgrid[0:rows, 0:cols].astype(float)
    x = np.stack([xx.ravel(), yy.ravel(), np.zeros(rows * cols)], axis=1)
    y = z.ravel()

    t0 = time.perf_counter()
    res = subprocess.run(
        [a.bin, "fit", "--data", path, "--format", "npy", "--max-points", str(a.n)],
        capture_output=True, text=True, check=True)
    t_ours = time.perf_counter() - t0
    ours = [l for l in res.stdout.splitlines() if "log marginal likelihood" in l][0]

    xs, ys = strided(x, y, a.n)
    mean, var = ys.mean(), ys.var()
    floor = max(1e-6 * var, sys.float_info.min)
    ext = max((xs.max(0) - xs.min(0)).max(), 1e-3)
    t0 = time.perf_counter()
    # The squared distances once (they do not depend on θ), as a careful SciPy user would.
    d2 = ((xs[:, None, :] - xs[None, :, :]) ** 2).sum(-1)
    best = None
    for ls, nf in [(0.1, 0.1), (0.3, 0.01), (1.0, 0.1)]:
        th0 = np.array([mean, np.log(var), np.log(ls * ext), np.log(nf * var)])
        r = minimize(nll, th0, args=(d2, ys, floor), method="L-BFGS-B")
        if best is None or r.fun < best.fun:
            best = r
    t_scipy = time.perf_counter() - t0
    print(f"points: {len(ys)} of a {rows} x {cols} raster ({path})")
    print(f"gpomcp: {t_ours:.2f} s, {ours.strip('# ')}")
    print(f"scipy : {t_scipy:.2f} s, log marginal likelihood {-best.fun:.4f} "
          f"(L-BFGS-B, numerical gradients, 3 starts, {best.nfev} evaluations in the best)")


if __name__ == "__main__":
    main()
