#!/usr/bin/env bash
# The obstacles evaluation (REPRODUCTION.md, "Obstacles"): the baselines suite (POMCP
# baseline and combined, random walk, greedy, lawnmower) on three environments with
# blocked cells, configs/field-ready: the dynamic function inside data/dynamic-lake.geojson,
# synthetic lake 1 inside data/lake-synthetic-1-shore.geojson, and the Salish Sea's depth
# (a real raster, land as no-data obstacles); then the trajectories figure.
#
#   scripts/obstacles-eval.sh [BIN] [OUT]     # SEEDS=0..10 by default
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/gpomcp}"
out="${2:-runs/obstacles-eval}"
seeds="${SEEDS:-0..10}"
for env in dynamic-shore lake-shore salish; do
  "$bin" experiment baselines --env "$env" --configs configs/field-ready --seeds "$seeds" --out "$out/$env"
done
"$bin" plot "$out/dynamic-shore" --png
