#!/usr/bin/env python3
"""The planning-deadline evaluation's table (REPRODUCTION.md, "Plans within a deadline")
from the runs scripts/deadline-eval.sh writes: per setting, the simulations per planning
call (mean, and the 5th-95th percentile over every call of every seed), the accumulated
reward (mean ± std over seeds) and its paired difference to the fixed 150-simulation
baseline over the same seeds, with a 95 % CI (Student t, n − 1 degrees of freedom; the
quantile for the seed count is tabulated below from scipy.stats.t.ppf(0.975, n - 1)),
and the wall time per episode.

    python3 scripts/deadline_table.py [RUNS]    # default runs/deadline-eval
"""
import csv
import json
import math
import statistics as st
import sys
from pathlib import Path

# scipy.stats.t.ppf(0.975, df) for df = 1..30.
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def runs(d):
    out = {}
    for s in sorted(d.glob("seed-*")):
        summ = json.loads((s / "summary.json").read_text())
        with open(s / "steps.csv") as f:
            calls = [int(r["simulations"]) for r in csv.DictReader(f) if r["planning_call"] and int(r["simulations"]) > 0]
        out[summ["seed"]] = (summ["accumulated_reward"], calls, summ["wall_seconds"], summ["map_rmse"])
    return out


def main():
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/deadline-eval")
    base = runs(root / "fixed")
    print("| setting | simulations per call: mean [p5, p95] | accumulated reward (mean ± std) | Δ reward vs fixed 150 (paired 95 % CI) | map RMSE (mean) | wall s / episode |")
    print("|---|---|---|---|---|---|")
    for t in ["fixed", "10", "50", "200"]:
        r = runs(root / t)
        seeds = sorted(set(r) & set(base))
        rew = [r[s][0] for s in seeds]
        calls = sorted(c for s in seeds for c in r[s][1])
        pct = lambda q: calls[min(len(calls) - 1, int(q * len(calls)))]
        d = [r[s][0] - base[s][0] for s in seeds]
        n = len(d)
        if t == "fixed":
            delta = "(reference)"
        else:
            m, h = st.mean(d), T975[n - 2] * st.stdev(d) / math.sqrt(n)
            delta = f"{m:+.2f} [{m - h:+.2f}, {m + h:+.2f}]"
        name = "fixed 150 simulations (paper)" if t == "fixed" else f"time_budget_ms = {t}"
        print(f"| {name} | {st.mean(calls):,.0f} [{pct(0.05):,}, {pct(0.95):,}] | {st.mean(rew):.2f} ± {st.stdev(rew):.2f} | {delta} | {st.mean(r[s][3] for s in seeds):.4f} | {st.mean(r[s][2] for s in seeds):.2f} |")


main()
