#!/usr/bin/env bash
# The noisy-sensor evaluation (REPRODUCTION.md, "Noisy sensors"): the baselines suite
# (POMCP baseline and combined, random walk, greedy, lawnmower) at sensor noise
# σ = f × the field's standard deviation, f ∈ {0, 0.1, 0.3, 1}, on the dynamic function
# (our fitted GP, configs/fitted-gp) and synthetic lake 1 (configs/lake). Each config is the
# suite's own with `sensor_noise = σ` added and its GP noise raised to σ² + the fitted
# noise (the belief told how noisy the sensor is); a lake's ground truth is the kNN mean of
# its survey (see below), the same field at every σ.
#
#   scripts/noise-eval.sh [BIN] [OUT]        # SEEDS=0..10 by default; ONLY=ENV runs one env
#   python3 scripts/noise_table.py [OUT]     # the tables
#
# The fields' standard deviations (over every planning cell's ground truth; lake 1's of its
# kNN truth) are given, not computed here: REPRODUCTION.md says how they were measured.
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/gpomcp}"
out="${2:-runs/noise-eval}"
seeds="${SEEDS:-0..10}"
root="$(pwd)"

# env prefix, its configs' directory, its field's standard deviation
cases=(
  "dynamic configs/fitted-gp ${DYNAMIC_STD:-0.16393475440538866}"
  "lake-synthetic-1 configs/lake ${LAKE1_STD:-1.7207219599423984}"
)

for case in "${cases[@]}"; do
  read -r env dir std <<<"$case"
  [[ -n "${ONLY:-}" && "$ONLY" != "$env" ]] && continue
  for f in 0 0.1 0.3 1; do
    sigma="$(python3 -c "print(repr($f * $std))")"
    cfgs="$out/configs/$env-f$f"
    mkdir -p "$cfgs"
    for name in baseline combined; do
      python3 - "$dir/$env-$name.toml" "$cfgs/$env-$name.toml" "$sigma" "$root" <<'PY'
import re, sys
src, dst, sigma, root = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
text = open(src).read()
# The lake's data path is relative to its config: made absolute for the copy.
text = text.replace('data = "../../data/', f'data = "{root}/data/')
# A ground truth interpolated by the config's own GP (the lakes' `interpolation = "gp"`)
# would change with the raised GP noise: the field must stay the same at every σ, so it is
# the k-nearest-samples mean (k = 10, the published code's), which no [gp] key touches.
text = text.replace('interpolation = "gp"', 'interpolation = "knn"')
fitted = float(re.search(r"^noise = (\S+)", text, re.M).group(1))
text = re.sub(r"^noise = \S+", f"noise = {sigma * sigma + fitted!r}", text, count=1, flags=re.M)
if sigma > 0:
    text = text.replace("[environment]\n", f"[environment]\nsensor_noise = {sigma!r}\n", 1)
open(dst, "w").write(text)
PY
    done
    "$bin" experiment baselines --env "$env" --configs "$cfgs" --seeds "$seeds" \
      --backend cpu --out "$out/$env-f$f" --force
  done
done
