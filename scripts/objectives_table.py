#!/usr/bin/env python3
"""Issue 27's evaluation tables (REPRODUCTION.md, "Objectives") from the sweeps'
results.jsonl: per planner x reward kind the mean +- std of accumulated reward, map RMSE,
max_found and wall time, and the paired 95 % CIs (t distribution, matched by seed) of the
issue's targets: POMCP with information_gain vs lawnmower and random walk in map RMSE,
POMCP with expected_improvement / max_value_entropy vs random walk in accumulated reward.

    scripts/objectives_table.py RUN_DIR FIXED_RUN_DIR   (the two sweeps of one environment)
"""
import json
import math
import statistics
import sys

# The t distribution's 0.975 quantile for df = 1..30 (mpmath 1.3: findroot of
# 1 - betainc(df/2, 1/2, 0, df/(df + t^2), regularized=True)/2 = 0.975, 50 digits).
T975 = [12.706204736174705, 4.302652729749464, 3.1824463052837095, 2.7764451051977943,
        2.5705818356363155, 2.44691185114497, 2.3646242515927853, 2.3060041352041667,
        2.2621571627982053, 2.228138851986275, 2.2009851600916397, 2.178812829667229,
        2.1603686564627926, 2.144786687917804, 2.1314495455597755, 2.1199052992212546,
        2.109815577833317, 2.1009220402410387, 2.0930240544083096, 2.085963447265865,
        2.0796138447276804, 2.0738730679040263, 2.0686576104190486, 2.063898561628026,
        2.0595385527532977, 2.055529438642873, 2.0518305164802855, 2.048407141795245,
        2.0452296421327043, 2.042272456301238]


def lines(path):
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line and not line.startswith('{"format"'):
                d = json.loads(line)
                if "seed" in d:
                    yield d


def label(e):
    p = e.get("params", {})
    planner = p.get("planner.kind", "pomcp")
    reward = p.get("reward", {}).get("kind")
    return planner if reward is None else f"{planner} / {reward}"


def paired(a, b, metric):
    """Mean of a − b over common seeds with its 95 % CI."""
    bs = {e["seed"]: e[metric] for e in b if e.get(metric) is not None}
    d = [e[metric] - bs[e["seed"]] for e in a if e.get(metric) is not None and e["seed"] in bs]
    n = len(d)
    m = sum(d) / n
    if n < 2:
        return m, None, None, n
    h = T975[n - 2] * statistics.stdev(d) / math.sqrt(n)
    return m, m - h, m + h, n


def fmt_ci(m, lo, hi, digits):
    if lo is None:
        return f"{m:+.{digits}f}"
    return f"{m:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"


def main():
    groups = {}
    for path in sys.argv[1:]:
        for e in lines(f"{path}/results.jsonl"):
            groups.setdefault(label(e), []).append(e)
    print("| planner / reward | accumulated reward | map RMSE | max found | regret | wall time (s) | runs |")
    print("|---|---|---|---|---|---|---|")
    for name, g in groups.items():
        def ms(metric, d):
            v = [e[metric] for e in g if e.get(metric) is not None]
            if not v:
                return "—"
            s = statistics.stdev(v) if len(v) > 1 else 0.0
            return f"{statistics.mean(v):.{d}f} ± {s:.{d}f}"
        print(f"| {name} | {ms('accumulated_reward', 2)} | {ms('map_rmse', 4)} | "
              f"{ms('max_found', 3)} | {ms('regret', 3)} | {ms('wall_seconds', 2)} | {len(g)} |")
    print()
    print("| target | paired difference (95 % CI) | holds |")
    print("|---|---|---|")
    checks = [("pomcp / information_gain", other, "map_rmse", "lower map RMSE than")
              for other in ("lawnmower", "random_walk")]
    checks += [(f"pomcp / {k}", "random_walk", "accumulated_reward", "more reward than")
               for k in ("expected_improvement", "max_value_entropy")]
    for a, b, metric, what in checks:
        if a not in groups or b not in groups:
            continue
        m, lo, hi, n = paired(groups[a], groups[b], metric)
        lower = metric == "map_rmse"
        holds = hi is not None and ((hi < 0) if lower else (lo > 0))
        print(f"| `{a}` {what} `{b}` ({metric}, n = {n}) | {fmt_ci(m, lo, hi, 4 if lower else 2)} | "
              f"{'yes' if holds else 'no'} |")


if __name__ == "__main__":
    main()
