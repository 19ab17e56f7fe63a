#!/usr/bin/env bash
# Issue 15's evaluation: the `adaptive` suite (fixed, the environment's best searched curve,
# beta(6, 1), adaptive, combined, combined + adaptive) on the paper setting (published GP),
# our fitted GP and both synthetic lakes, seeds 0-9, CPU backend, with paired 95 % CIs
# (DIR/table.md) and the allocation figures (DIR/allocation-*.svg; `gpomcp plot DIR` adds
# reward.svg and rollouts.svg).
#   scripts/adaptive-eval.sh [BIN] [OUT]
# A rerun into the same OUT continues it (`--resume`: finished seeds are kept).
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/gpomcp}"
out="${2:-runs/adaptive-eval}"
seeds="${SEEDS:-0..10}"
for spec in dynamic:configs:reference dynamic:configs/fitted-gp:fitted \
            lake-synthetic-1:configs/lake:lake1 lake-synthetic-2:configs/lake:lake2; do
  IFS=: read -r env dir name <<<"$spec"
  nice -n 5 "$bin" experiment adaptive --env "$env" --configs "$dir" --seeds "$seeds" --out "$out/$name" --resume
  "$bin" plot "$out/$name" >/dev/null
done
