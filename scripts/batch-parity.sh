#!/usr/bin/env bash
# One lockstep batch of many short episodes on the GPU backend against the CPU backend:
# the paper's baseline cut to 20 steps (150 simulations per call), seeds 0..N, run once
# with --backend gpu (one lockstep batch) and once with --backend cpu, then every
# episode's steps.csv compared without its planning_seconds column (wall time).
#   bash scripts/batch-parity.sh BIN OUT [EPISODES]   (default 4900: the paper's grid)
set -euo pipefail
BIN=${1:?usage: batch-parity.sh BIN OUT [EPISODES]}
OUT=${2:?usage: batch-parity.sh BIN OUT [EPISODES]}
N=${3:-4900}
mkdir -p "$OUT"
CFG="$OUT/baseline-20-steps.toml"
sed -e 's/^steps = 200$/steps = 20/' -e 's/^total_simulations = 30000$/total_simulations = 3000/' \
    "$(dirname "$0")/../configs/dynamic-baseline.toml" > "$CFG"
grep -q '^steps = 20$' "$CFG" && grep -q '^total_simulations = 3000$' "$CFG"
for backend in gpu cpu; do
    rm -rf "$OUT/$backend"
    start=$(date +%s.%N)
    # Peak resident memory too: on lavapipe the "device" memory is the process's.
    XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp} python3 - "$OUT/$backend.rss" "$BIN" run --config "$CFG" \
        --seeds "0..$N" --backend "$backend" --out "$OUT/$backend" > "$OUT/$backend.log" 2>&1 <<'PY'
import resource, subprocess, sys
rc = subprocess.call(sys.argv[2:])
open(sys.argv[1], "w").write(str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))
sys.exit(rc)
PY
    end=$(date +%s.%N)
    echo "$backend: $N episodes in $(echo "$end - $start" | bc) s, peak RSS $(($(cat "$OUT/$backend.rss") / 1024)) MiB ($(grep -m1 '^backend' "$OUT/$backend.log" || true))"
done
same=0
for ((s = 0; s < N; s++)); do
    if cmp -s <(cut -d, -f1-12,14- "$OUT/gpu/seed-$s/steps.csv") \
              <(cut -d, -f1-12,14- "$OUT/cpu/seed-$s/steps.csv"); then
        same=$((same + 1))
    else
        echo "seed $s differs"
    fi
done
echo "$same of $N episodes identical (every step's action, cell, value, reward and simulations)"
