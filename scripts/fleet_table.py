#!/usr/bin/env python3
"""The fleet evaluation's tables (REPRODUCTION.md, "Fleets") from the runs
scripts/fleet-eval.sh writes: per environment, one row per (robots N, planner) with the
accumulated reward (the fleet's sum of the ground truth), the final map RMSE (over every
robot's samples) and the wall time per episode, mean ± std over the seeds, and paired
95 % confidence intervals over the same seeds (Student t, n − 1 degrees of freedom):
`sequential` − `independent` at the same N, and each planner − one robot's POMCP (N = 1).

    python3 scripts/fleet_table.py [RUNS]      # default runs/fleet-eval

Standard library only; the t quantile is scripts/noise_table.py's (incomplete beta
function and bisection).
"""
import csv
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from noise_table import fmt_ci, mean_std, paired, t_quantile  # noqa: E402

ENVS = [("dynamic", 2), ("lake-1", 1), ("lake-2", 1)]
ROWS = [(1, "sequential"), (1, "lawnmower"), (1, "random-walk")] + [
    (n, p) for n in (2, 4) for p in ("sequential", "independent", "lawnmower", "random-walk")
]
NAMES = {
    "sequential": "POMCP sequential",
    "independent": "POMCP independent",
    "lawnmower": "lawnmower strips",
    "random-walk": "random walks",
}
KEYS = ("accumulated_reward", "map_rmse", "wall_seconds")


def load(runs, env, n, planner):
    """{seed: (accumulated_reward, map_rmse, wall_seconds)} of one config's run."""
    out = {}
    for f in sorted((runs / f"{env}-n{n}-{planner}").glob("seed-*/summary.json")):
        s = json.loads(f.read_text())
        out[s["seed"]] = tuple(s[k] for k in KEYS)
    return out


def table(runs, env, digits):
    data = {(n, p): load(runs, env, n, p) for n, p in ROWS}
    seeds = sorted(set.intersection(*(set(d) for d in data.values())))
    print(f"\n{env}, seeds {seeds[0]}–{seeds[-1]} (n = {len(seeds)}), N × steps = 200\n")
    print("| N | planner | reward (mean ± std) | Δ reward seq − ind | Δ reward vs N = 1 POMCP "
          "| map RMSE (mean ± std) | Δ RMSE seq − ind | Δ RMSE vs N = 1 POMCP | wall s/episode |")
    print("|---|---|---|---|---|---|---|---|---|")
    one = data[(1, "sequential")]
    for n, p in ROWS:
        d = data[(n, p)]
        name = "POMCP (one robot)" if n == 1 and p == "sequential" else NAMES[p]
        cols = []
        for k, dg in ((0, digits), (1, 4)):
            v = [d[s][k] for s in seeds]
            m, sd = mean_std(v)
            if p == "sequential" and n > 1:
                ind = data[(n, "independent")]
                vs_ind = fmt_ci(*paired(v, [ind[s][k] for s in seeds]), dg)
            else:
                vs_ind = ""
            vs_one = "(reference)" if (n, p) == (1, "sequential") else fmt_ci(
                *paired(v, [one[s][k] for s in seeds]), dg)
            cols += [f"{m:.{dg}f} ± {sd:.{dg}f}", vs_ind, vs_one]
        wall, _ = mean_std([d[s][2] for s in seeds])
        print(f"| {n} | {name} | " + " | ".join(cols) + f" | {wall:.2f} |")


# Each environment's cell size and GP lengthscale (workspace units, from its config):
# how near two robots must be for one's sample to move the other's belief.
SCALES = {"dynamic": (0.6, 3.798703), "lake-1": (3.0, 7.600868), "lake-2": (3.0, 7.404569)}


def pair_table(runs, prefix, title, rows):
    """POMCP sequential vs independent under another budget or objective: per
    environment and N, both rows' reward, RMSE and wall time, and the paired CI of
    sequential − independent (`rows`: the N with both, plus N = 1 where it was run)."""
    print(f"\n{title}\n")
    print("| env | N | coordination | reward (mean ± std) | Δ reward seq − ind "
          "| map RMSE (mean ± std) | Δ RMSE seq − ind | wall s/episode |")
    print("|---|---|---|---|---|---|---|---|")
    for env, digits in ENVS:
        for n in rows:
            for p in ("sequential", "independent") if n > 1 else ("sequential",):
                d = load(runs, f"{env}-{prefix}" if prefix else env, n, p)
                if not d:
                    continue
                other = load(runs, f"{env}-{prefix}" if prefix else env, n, "independent")
                seeds = sorted(d)
                cols = []
                for k, dg in ((0, digits), (1, 4)):
                    v = [d[s][k] for s in seeds]
                    m, sd = mean_std(v)
                    ci = (fmt_ci(*paired(v, [other[s][k] for s in seeds]), dg)
                          if p == "sequential" and n > 1 else "")
                    cols += [f"{m:.{dg}f} ± {sd:.{dg}f}", ci]
                wall, _ = mean_std([d[s][2] for s in seeds])
                name = "one robot" if n == 1 else p
                print(f"| {env} | {n} | {name} | " + " | ".join(cols) + f" | {wall:.2f} |")


def closeness(runs, env, n, planner, seeds):
    """Per seed: the moves that yielded, the mean distance from a robot to its nearest
    teammate (in lengthscales) and the share of robot-steps with a teammate within one
    lengthscale, over every step after the start."""
    cell, ls = SCALES[env]
    out = []
    for seed in seeds:
        d = runs / f"{env}-n{n}-{planner}" / f"seed-{seed}"
        summary = json.loads((d / "summary.json").read_text())
        yields = sum(r["yielded_moves"] for r in summary["fleet"]["per_robot"])
        rows = list(csv.DictReader(open(d / "steps.csv", newline="")))
        near, close, count = 0.0, 0, 0
        for i in range(n, len(rows), n):
            xy = [(int(r["ix"]), int(r["iy"])) for r in rows[i:i + n]]
            for a in range(n):
                m = min(math.dist(xy[a], xy[b]) for b in range(n) if b != a) * cell / ls
                near += m
                close += m <= 1.0
                count += 1
        out.append((yields, near / count, close / count))
    return out


def closeness_table(runs):
    print("\nWhy coordination matters little: per episode (mean over seeds), the moves that "
          "yielded to a teammate, the mean distance to the nearest teammate in GP lengthscales, "
          "and the share of robot-steps with a teammate within one lengthscale.\n")
    print("| env | N | coordination | yielded moves | nearest teammate (lengthscales) "
          "| within 1 lengthscale |")
    print("|---|---|---|---|---|---|")
    for env, _ in ENVS:
        seeds = sorted(int(p.name[5:]) for p in (runs / f"{env}-n2-sequential").glob("seed-*"))
        for n in (2, 4):
            for planner in ("sequential", "independent"):
                c = closeness(runs, env, n, planner, seeds)
                y, d, w = (sum(v[k] for v in c) / len(c) for k in range(3))
                print(f"| {env} | {n} | {planner} | {y:.1f} | {d:.2f} | {100 * w:.1f} % |")


if __name__ == "__main__":
    runs = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/fleet-eval")
    print(f"t(0.975, 9) = {t_quantile(0.975, 9):.6f}")
    for env, digits in ENVS:
        table(runs, env, digits)
    closeness_table(runs)
    pair_table(runs, "each", "200 steps for every robot (N × 200 samples in all, 150 "
               "simulations per call), POMCP only; N = 1 is the first table's.", (2, 4))
    pair_table(runs, "information_gain", "`[reward] kind = \"information_gain\"`, "
               "N × steps = 200, POMCP only.", (1, 2, 4))
