"""gpomcp from Python, notebook style (a plain script; CI runs it).

1. Make a 2-D NumPy field (two chlorophyll-like plumes) and fit a GP to scattered noisy
   samples of it (`gpomcp.fit`).
2. Plan on it with POMCP through the live interface (`gpomcp.Planner`: plan, move,
   observe), then with a random-walk baseline written here, on the same ground truth.
3. Print both accumulated rewards and, if matplotlib is installed, plot the two paths.

    pip install .            # at the repository root (needs a Rust toolchain and maturin)
    python examples/notebook.py [--out DIR] [--steps N]
"""

import argparse
import os

import numpy as np

import gpomcp

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", default="out/notebook", help="directory of the figure")
parser.add_argument("--steps", type=int, default=60, help="samples per episode")
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()

# 1. The field: 40 x 30 cells of 1 m, rows = y.
yy, xx = np.mgrid[0:30, 0:40].astype(float)
values = 4.0 * np.exp(-((xx - 28) ** 2 + (yy - 8) ** 2) / 30.0) + 2.5 * np.exp(
    -((xx - 9) ** 2 + (yy - 22) ** 2) / 20.0
)
rng = np.random.default_rng(args.seed)
idx = rng.choice(values.size, size=150, replace=False)
X = np.column_stack([xx.flat[idx], yy.flat[idx]])
y = values.flat[idx] + 0.05 * rng.normal(size=idx.size)
gp = gpomcp.fit(X, y)
print("fitted GP:", {k: round(v, 4) for k, v in gp.items()})

# The ground truth between cells is the array itself (k = 1 nearest cell).
field = gpomcp.Field.from_array(values, cell_size=1.0, k=1)
config = {
    "environment": {"kind": "dynamic"},  # replaced by field= below
    "gp": gp,
    "reward": {"c": 3.0},
    "episode": {"steps": args.steps, "total_simulations": 100 * args.steps},
}

# 2a. POMCP through the live interface: the robot measures, asks where next, moves.
planner = gpomcp.Planner(config, seed=args.seed, field=field)
position = planner.start_position
planner.observe(position, planner.truth(position))
pomcp_path = [position]
while planner.budget > 1:
    plan = planner.plan()
    position = plan["position"]  # a real robot would drive there, then measure
    planner.observe(position, planner.truth(position))
    pomcp_path.append(position)
pomcp_reward = planner.records()[-1]["accumulated_reward"]
mean, std = planner.belief(np.column_stack([xx.ravel(), yy.ravel()]))

# The same episode through the batch API gives the same number.
[summary] = gpomcp.run(config, seeds=[args.seed], backend="cpu", field=field)
assert summary["accumulated_reward"] == pomcp_reward, (summary, pomcp_reward)

# 2b. The baseline: a random walk over the same moves (off-grid moves are not taken).
moves = [a[:2] for a in planner.grid["actions"]]
cell = np.array(field.start[:2])
walk_path = [tuple(cell.astype(float))]
walk_reward = values[cell[1], cell[0]]
for _ in range(args.steps - 1):
    while True:
        nxt = cell + moves[rng.integers(len(moves))]
        if 0 <= nxt[0] < values.shape[1] and 0 <= nxt[1] < values.shape[0]:
            break
    cell = nxt
    walk_path.append(tuple(cell.astype(float)))
    walk_reward += values[cell[1], cell[0]]

print(f"POMCP:       accumulated reward {pomcp_reward:.3f} over {args.steps} samples")
print(f"random walk: accumulated reward {walk_reward:.3f} over {args.steps} samples")
print(f"belief after POMCP: mean in [{mean.min():.2f}, {mean.max():.2f}], "
      f"std in [{std.min():.3f}, {std.max():.3f}]")

# 3. The paths, if matplotlib is there.
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib is not installed: no figure")
else:
    os.makedirs(args.out, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 5))
    im = ax.imshow(values, origin="lower", cmap="viridis")
    fig.colorbar(im, ax=ax, label="field value")
    for path, label, colour in [
        (pomcp_path, f"POMCP ({pomcp_reward:.1f})", "white"),
        (walk_path, f"random walk ({walk_reward:.1f})", "orange"),
    ]:
        p = np.array(path)
        ax.plot(p[:, 0], p[:, 1], "-o", ms=2, color=colour, label=label)
    ax.legend(loc="upper left")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    out = os.path.join(args.out, "paths.png")
    fig.savefig(out, dpi=120)
    print(f"figure in {out}")
