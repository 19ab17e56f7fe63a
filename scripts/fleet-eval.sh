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
# EACH=1 runs the other budget instead: 200 steps for every robot (N × 200 samples in all),
# POMCP sequential and independent only, N ∈ $EACH_N (default "2 4"; N = 1 is the run
# above's).
# REWARD=KIND (e.g. information_gain) runs POMCP sequential and independent under that
# `[reward] kind` instead, at the first budget (names ENV-KIND-nN-...).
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
  for n in ${EACH_N:-1 2 4}; do
    steps=$((200 / n))
    methods="sequential independent lawnmower random-walk"
    [[ "$n" == 1 ]] && methods="sequential lawnmower random-walk"
    prefix="$env"
    if [[ -n "${EACH:-}" ]]; then
      # EACH_N, when given, lists the N to run (never 1: that is the other budget's run).
      [[ "$n" == 1 ]] && continue
      steps=200
      methods="sequential independent"
      prefix="$env-each"
    fi
    if [[ -n "${REWARD:-}" ]]; then
      methods="sequential independent"
      [[ "$n" == 1 ]] && methods="sequential"
      prefix="$env-$REWARD"
    fi
    for m in $methods; do
      name="$prefix-n$n-$m"
      cfg="$out/configs/$name.toml"
      mkdir -p "$out/configs"
      python3 - "$src" "$cfg" "$n" "$steps" "$m" "$root" "${REWARD:-}" <<'PY'
import re, sys
src, dst, n, steps, method, root, reward = sys.argv[1:]
n, steps = int(n), int(steps)
text = open(src).read()
# The lakes' data path is relative to their config: made absolute for the copy.
text = text.replace('data = "../../data/', f'data = "{root}/data/')
text = re.sub(r"^steps = \d+", f"steps = {steps}", text, count=1, flags=re.M)
text = re.sub(r"^total_simulations = \d+", f"total_simulations = {150 * steps}", text,
              count=1, flags=re.M)
if reward:
    text = re.sub(r'^kind = "mean_plus_c_std"', f'kind = "{reward}"', text, count=1, flags=re.M)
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
