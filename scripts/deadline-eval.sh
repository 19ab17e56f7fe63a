#!/usr/bin/env bash
# The planning-deadline evaluation (REPRODUCTION.md, "Plans within a deadline"): the paper's
# baseline on its dynamic function (configs/dynamic-baseline.toml, 150 simulations per
# call) against the same config with `planner.time_budget_ms = T`, T ∈ {10, 50, 200}, and
# an allocation large enough (100,000 per call) that the deadline, not the allocation,
# ends every call. One episode at a time on one thread, so the calls' timing is what one
# core gives.
#
#   scripts/deadline-eval.sh [BIN] [OUT]     # SEEDS=0..10 by default
#   python3 scripts/deadline_table.py [OUT]  # the table
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/gpomcp}"
out="${2:-runs/deadline-eval}"
seeds="${SEEDS:-0..10}"
mkdir -p "$out/configs"
for t in fixed 10 50 200; do
  cfg="$out/configs/$t.toml"
  if [[ $t == fixed ]]; then
    cp configs/dynamic-baseline.toml "$cfg"
  else
    # The baseline with a deadline and 100,000 simulations per call (199 calls).
    sed -e "s/^total_simulations = .*/total_simulations = 19900000/" \
        -e "s/^\[planner\]$/[planner]\ntime_budget_ms = $t.0/" configs/dynamic-baseline.toml > "$cfg"
    grep -q "^time_budget_ms = $t.0" "$cfg" || { echo "no [planner] table to put the deadline in" >&2; exit 1; }
  fi
  "$bin" run --config "$cfg" --seeds "$seeds" --threads 1 --out "$out/$t"
done
