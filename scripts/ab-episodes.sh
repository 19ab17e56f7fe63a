#!/usr/bin/env bash
# Times baseline episodes of several gpomcp binaries, alternating them, so that a VM's
# drifting speed affects each alike (compare builds only within one run of this script).
#
#   scripts/ab-episodes.sh ROUNDS BIN [BIN ...]
#   CONFIG=configs/dynamic-baseline.toml SEEDS="0 1 2 3 4" scripts/ab-episodes.sh 6 old/gpomcp new/gpomcp
#   scripts/ab-episodes.sh 5 /tmp/old/target/release/gpomcp@/tmp/old/configs/dynamic-baseline.toml new/gpomcp
#
# BIN@FILE runs that binary on its own config file (an old build whose config keys differ).
# Per binary: the mean and median of the episodes' `wall_seconds` (summary.json) and the
# mean over seeds of each seed's fastest run. One thread, CPU backend.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] || { echo "usage: $0 ROUNDS BIN [BIN ...]" >&2; exit 2; }
rounds="$1"; shift
config="${CONFIG:-configs/dynamic-baseline.toml}"
seeds="${SEEDS:-0 1 2 3 4}"
out="$(mktemp -d)"; log="$out/times.tsv"
trap 'rm -rf "$out"' EXIT
for _ in $(seq "$rounds"); do
  for arg in "$@"; do
    bin="${arg%%@*}"; cfg="$config"
    [ "$bin" = "$arg" ] || cfg="${arg#*@}"
    for s in $seeds; do
      # A fresh output directory (no --force: old builds lack it).
      rm -rf "$out/run"
      "$bin" run --config "$cfg" --seed "$s" --backend cpu --threads 1 --out "$out/run" \
        >/dev/null 2>"$out/err" || { cat "$out/err" >&2; exit 1; }
      python3 -c 'import json, sys; print(sys.argv[1], sys.argv[2], json.load(open(sys.argv[3]))["wall_seconds"], sep="\t")' \
        "$bin" "$s" "$out/run/summary.json" >>"$log"
    done
  done
done
python3 - "$log" <<'PY'
import collections, statistics, sys
runs, per_seed = collections.defaultdict(list), collections.defaultdict(list)
for line in open(sys.argv[1]):
    b, s, t = line.rstrip("\n").split("\t")
    runs[b].append(float(t)); per_seed[b, s].append(float(t))
for b, ts in runs.items():
    fastest = statistics.mean(min(v) for (bb, _), v in per_seed.items() if bb == b)
    print(f"{b}\tmean {statistics.mean(ts):.4f} s\tmedian {statistics.median(ts):.4f} s\t"
          f"mean of fastest per seed {fastest:.4f} s\t({len(ts)} episodes)")
PY
