#!/usr/bin/env bash
# Golden outputs: a fingerprint of every config's CPU trajectories, to prove that a refactor
# or a new default-off option leaves results bit for bit unchanged.
#
#   scripts/golden.sh record [BIN] [OUT]   # write the fingerprints (default tests/golden/cpu.tsv)
#   scripts/golden.sh check  [BIN] [FILE] [CONFIG_REGEX]  # recompute and compare
#   GOLDEN_SEEDS=0..2 scripts/golden.sh check ...          # a subset of the seeds (CI)
#
# One line per (config, seed): sha256 of steps.csv's result columns (everything but the
# timing column, selected by name so new columns do not disturb it), then the summary's
# accumulated_reward and total_simulations as written (exact float round-trip). Seeds 0-4,
# CPU backend, for every episode config under configs/ (grid-search files and configs with
# a planning deadline excluded).
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-check}"
bin="${2:-target/release/gpomcp}"
file="${3:-tests/golden/cpu.tsv}"
filter="${4:-.}"
seeds="${GOLDEN_SEEDS:-0..5}"

configs() {
  find configs -name '*.toml' | LC_ALL=C sort | while read -r c; do
    grep -q '^\[grid_search\]\|^\[sweep\]\|^\[grid\]' "$c" && continue
    grep -q '^\[environment\]' "$c" || continue
    # A planning deadline makes a run depend on the machine's speed: nothing to pin.
    grep -q '^time_budget_ms' "$c" && continue
    echo "$c"
  done | grep -E -- "$filter"
}

fingerprint() {
  local cfg="$1" out
  out="$(mktemp -d)"
  "$bin" run --config "$cfg" --seeds "$seeds" --backend cpu --threads 0 --out "$out" >/dev/null 2>&1 || {
    echo "error: $bin run --config $cfg failed" >&2
    "$bin" run --config "$cfg" --seeds "$seeds" --backend cpu --threads 0 --out "$out" >&2 || true
    rm -rf "$out"
    return 1
  }
  for d in "$out"/seed-*; do
    local seed="${d##*/seed-}"
    local h
    h="$(python3 - "$d/steps.csv" <<'PY'
import csv, hashlib, sys
cols = ["step", "action", "ix", "iy", "iz", "value", "accumulated_reward", "planning_call",
        "simulations", "total_simulations", "committed_steps", "commit_tests"]
h = hashlib.sha256()
with open(sys.argv[1], newline="") as f:
    for row in csv.DictReader(f):
        h.update(("\t".join(row[c] for c in cols) + "\n").encode())
print(h.hexdigest())
PY
)"
    local s
    s="$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(repr(d["accumulated_reward"]), d["total_simulations"])' "$d/summary.json")"
    printf '%s\t%s\t%s\t%s\n' "$cfg" "$seed" "$h" "$s"
  done
  rm -rf "$out"
}

case "$mode" in
  record)
    mkdir -p "$(dirname "$file")"
    tmp="$file.tmp.$$"
    : >"$tmp"
    for c in $(configs); do fingerprint "$c" >>"$tmp"; done
    LC_ALL=C sort -o "$tmp" "$tmp"
    mv "$tmp" "$file"
    echo "recorded $(wc -l <"$file") fingerprints in $file"
    ;;
  check)
    tmp="$(mktemp)"
    for c in $(configs); do fingerprint "$c" >>"$tmp"; done
    LC_ALL=C sort -o "$tmp" "$tmp"
    # Compare only the (config, seed) pairs recomputed (a filter or GOLDEN_SEEDS may
    # select a subset).
    want="$(mktemp)"
    awk -F'\t' 'NR == FNR { keep[$1 FS $2] = 1; next } (($1 FS $2) in keep)' "$tmp" "$file" | LC_ALL=C sort >"$want"
    if diff "$want" "$tmp"; then
      echo "golden: $(wc -l <"$tmp") fingerprints identical"
    else
      echo "golden: outputs differ from $file (< recorded, > now)" >&2
      exit 1
    fi
    rm -f "$tmp" "$want"
    ;;
  *)
    echo "usage: $0 record|check [BIN] [FILE] [CONFIG_REGEX]" >&2
    exit 2
    ;;
esac
