#!/usr/bin/env python3
"""The noisy-sensor evaluation's tables (REPRODUCTION.md, "Noisy sensors") from the runs
scripts/noise-eval.sh writes: per environment, one row per (σ factor, planner) with the
accumulated reward (the ground truth's sum) and the final map RMSE, mean ± std over the
seeds, and two paired 95 % confidence intervals over the same seeds (Student t, n − 1
degrees of freedom): the difference to the POMCP baseline at the same σ, and the difference
to the same planner without noise (σ = 0).

    python3 scripts/noise_table.py [RUNS]      # default runs/noise-eval

Standard library only: the t quantile comes from the regularised incomplete beta function
(Numerical Recipes' continued fraction) and bisection.
"""
import json
import math
import sys
from pathlib import Path

FACTORS = ["0", "0.1", "0.3", "1"]
PLANNERS = ["baseline", "combined", "random-walk", "greedy", "lawnmower"]
NAMES = {
    "baseline": "POMCP baseline",
    "combined": "POMCP combined",
    "random-walk": "random walk",
    "greedy": "greedy",
    "lawnmower": "lawnmower",
}


def betacf(a, b, x):
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny, qab, qap, qam = 1e-300, a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        m2 = 2 * m
        for aa in (m * (b - m) * x / ((qam + m2) * (a + m2)),
                   -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))):
            d = 1.0 + aa * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + aa / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < 1e-15:
            break
    return h


def betainc(a, b, x):
    """The regularised incomplete beta function I_x(a, b)."""
    if x <= 0.0 or x >= 1.0:
        return 0.0 if x <= 0.0 else 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                     + a * math.log(x) + b * math.log(1.0 - x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * betacf(a, b, x) / a
    return 1.0 - front * betacf(b, a, 1.0 - x) / b


def t_cdf(t, df):
    p = 0.5 * betainc(df / 2.0, 0.5, df / (df + t * t))
    return 1.0 - p if t > 0 else p


def t_quantile(q, df):
    lo, hi = 0.0, 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if t_cdf(mid, df) < q else (lo, mid)
    return 0.5 * (lo + hi)


def mean_std(v):
    m = sum(v) / len(v)
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))


def paired(a, b):
    """Mean of a − b and its 95 % CI, paired by seed."""
    d = [x - y for x, y in zip(a, b)]
    m, s = mean_std(d)
    h = t_quantile(0.975, len(d) - 1) * s / math.sqrt(len(d))
    return m, m - h, m + h


def load(runs, env, factor, planner):
    """{seed: (accumulated_reward, map_rmse)} of one config's run."""
    out = {}
    for f in sorted((runs / f"{env}-f{factor}" / f"{env}-{planner}").glob("seed-*/summary.json")):
        s = json.loads(f.read_text())
        out[s["seed"]] = (s["accumulated_reward"], s["map_rmse"])
    return out


def fmt_ci(m, lo, hi, digits):
    return f"{m:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"


def table(runs, env, digits):
    data = {(f, p): load(runs, env, f, p) for f in FACTORS for p in PLANNERS}
    seeds = sorted(set.intersection(*(set(d) for d in data.values())))
    print(f"\n{env}, seeds {seeds[0]}–{seeds[-1]} (n = {len(seeds)})\n")
    print("| σ / std | planner | reward (mean ± std) | Δ reward vs POMCP baseline | Δ reward vs σ = 0 "
          "| map RMSE (mean ± std) | Δ RMSE vs POMCP baseline | Δ RMSE vs σ = 0 |")
    print("|---|---|---|---|---|---|---|---|")
    for f in FACTORS:
        base = data[(f, "baseline")]
        for p in PLANNERS:
            d, z = data[(f, p)], data[("0", p)]
            cols = []
            for k, dg in ((0, digits), (1, 4)):
                v = [d[s][k] for s in seeds]
                m, sd = mean_std(v)
                vs_base = "(reference)" if p == "baseline" else fmt_ci(*paired(v, [base[s][k] for s in seeds]), dg)
                vs_zero = "(reference)" if f == "0" else fmt_ci(*paired(v, [z[s][k] for s in seeds]), dg)
                cols += [f"{m:.{dg}f} ± {sd:.{dg}f}", vs_base, vs_zero]
            print(f"| {f} | {NAMES[p]} | " + " | ".join(cols) + " |")


if __name__ == "__main__":
    runs = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/noise-eval")
    print(f"t(0.975, 9) = {t_quantile(0.975, 9):.6f}")
    table(runs, "dynamic", 2)
    table(runs, "lake-synthetic-1", 1)
