#!/usr/bin/env bash
# The fleet evaluation (REPRODUCTION.md, "Fleets"): N ∈ {1, 2, 4} robots with the same
# total samples (N × steps = 200, 150 simulations per planning call, so every N spends the
# same simulations in all), POMCP with `sequential` and `independent` coordination beside
# N lawnmower strips and N random walks, on the dynamic function and both synthetic
# lakes, each environment's baseline config (configs/fitted-gp/dynamic-baseline.toml,
# configs/lake/lake-synthetic-{1,2}-baseline.toml) with only `[episode]`, `[planner] kind` and `[fleet]`
# changed. The GPs are the fitted ones the other evaluations use (configs/fitted-gp for the
# dynamic function: under the published GP's noise 0.69 one sample, real or fantasised,
# barely moves σ; configs/lake for the lakes). N = 1 runs each planner once (one robot has
# no coordination).
#
#   scripts/fleet-eval.sh [BIN] [OUT]        # SEEDS=0..10 by default; ONLY=ENV runs one env
#   python3 scripts/fleet_table.py [OUT]     # the tables
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/gpomcp}"
out="${2:-runs/fleet-eval}"
seeds="${SEEDS:-0..10}"
root="$(pwd)"

cases=(
  "dynamic configs/fitted-gp/dynamic-baseline.toml"
  "lake-1 configs/lake/lake-synthetic-1-baseline.toml"
  "lake-2 configs/lake/lake-synthetic-2-baseline.toml"
)

for case in "${cases[@]}"; do
  read -r env src <<<"$case"
  [[ -n "${ONLY:-}" && "$ONLY" != "$env" ]] && continue
  for n in 1 2 4; do
    steps=$((200 / n))
    methods="sequential independent lawnmower random-walk"
    [[ "$n" == 1 ]] && methods="sequential lawnmower random-walk"
    for m in $methods; do
      name="$env-n$n-$m"
      cfg="$out/configs/$name.toml"
      mkdir -p "$out/configs"
      python3 - "$src" "$cfg" "$n" "$steps" "$m" "$root" <<'PY'
import re, sys
src, dst, n, steps, method, root = sys.argv[1:]
n, steps = int(n), int(steps)
text = open(src).read()
# The lakes' data path is relative to their config: made absolute for the copy.
text = text.replace('data = "../../data/', f'data = "{root}/data/')
text = re.sub(r"^steps = \d+", f"steps = {steps}", text, count=1, flags=re.M)
text = re.sub(r"^total_simulations = \d+", f"total_simulations = {150 * steps}", text,
              count=1, flags=re.M)
kind = {"lawnmower": "lawnmower", "random-walk": "random_walk"}.get(method)
if kind:
    if "[planner]\n" in text:
        text = text.replace("[planner]\n", f'[planner]\nkind = "{kind}"\n', 1)
    else:
        text += f'\n[planner]\nkind = "{kind}"\n'
if n > 1:
    coordination = "independent" if method == "independent" else "sequential"
    text += f'\n[fleet]\nrobots = {n}\ncoordination = "{coordination}"\n'
open(dst, "w").write(text)
PY
      [[ -f "$out/$name/seed-$(( ${seeds#*..} - 1 ))/summary.json" ]] && continue
      "$bin" run --config "$cfg" --seeds "$seeds" --backend cpu --threads 1 \
        --out "$out/$name" --force
    done
  done
done
