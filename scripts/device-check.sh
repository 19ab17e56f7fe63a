#!/usr/bin/env bash
# One check of the GPU backend on whatever machine runs it (an H100/H200, or Mesa lavapipe
# here), unchanged: Vulkan setup, adapter and f64, the GPU parity and lockstep tests, the
# rollout benchmark (CPU on all cores vs GPU), a wave's latency breakdown, the belief
# tables' bytes and FLOPs with one 4,900-episode lockstep batch against the CPU, and the
# grid search timed on the GPU and on all CPU cores; ends with one markdown table.
#
#   scripts/device-check.sh           # the full check (a few minutes on an H100)
#   scripts/device-check.sh --quick   # reduced sizes: under 10 minutes on lavapipe
#
# Where cargo exists it builds (release) first; elsewhere it uses the binaries already in
# target/release (the gpomcp binary and the integration-test binary `it` from
# `cargo test --release --no-run`), so a machine without a toolchain can run it on a
# carried build. Set OUT to keep the logs (default: a temporary directory).
set -uo pipefail
cd "$(dirname "$0")/.."
quick=0
[ "${1:-}" = "--quick" ] && quick=1
out="${OUT:-$(mktemp -d)}"
mkdir -p "$out"
log() { echo "== $*" >&2; }
row=()
add() { row+=("| $1 | $2 |"); }

# --- Vulkan: the loader, a driver, a runtime dir --------------------------------------
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
if ! ldconfig -p 2>/dev/null | grep -q libvulkan.so.1; then
  echo "MISSING: the Vulkan loader (libvulkan.so.1). Install libvulkan1 (Debian) or carry it:" >&2
  echo "  apt-get download libvulkan1 && dpkg -x libvulkan1_*.deb / && ldconfig" >&2
  add "Vulkan loader" "missing (libvulkan1)"
fi
icds=$(ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json 2>/dev/null || true)
if command -v nvidia-smi >/dev/null 2>&1; then
  gpu_name=$(nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null | head -1)
  add "nvidia-smi" "$gpu_name"
  if ! echo "$icds" | grep -q nvidia && [ -z "${VK_DRIVER_FILES:-}" ]; then
    for f in /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json /usr/share/vulkan/icd.d/nvidia_icd.json; do
      [ -f "$f" ] && export VK_DRIVER_FILES="$f" && break
    done
    if [ -z "${VK_DRIVER_FILES:-}" ]; then
      lib=$(ldconfig -p | awk '/libGLX_nvidia.so.0/ {print $NF; exit}')
      if [ -n "$lib" ]; then
        # The driver is there but registers no Vulkan ICD: point the loader at it.
        printf '{"file_format_version":"1.0.0","ICD":{"library_path":"%s","api_version":"1.3.0"}}\n' "$lib" >"$out/nvidia_icd.json"
        export VK_DRIVER_FILES="$out/nvidia_icd.json"
      else
        echo "MISSING: no NVIDIA Vulkan ICD file and no libGLX_nvidia.so.0; set VK_DRIVER_FILES to the driver's nvidia_icd.json" >&2
      fi
    fi
  fi
fi
add "VK_DRIVER_FILES" "${VK_DRIVER_FILES:-(loader default: $(echo "$icds" | xargs -n1 basename 2>/dev/null | tr '\n' ' '))}"

# --- build ---------------------------------------------------------------------------
# cargo puts its output under CARGO_TARGET_DIR when that is set (relative to the
# repository root, where this script runs), so the binaries are looked for there.
target="${CARGO_TARGET_DIR:-target}"
bin="$target/release/gpomcp"
if command -v cargo >/dev/null 2>&1; then
  log "building (release)"
  cargo build --release >"$out/build.txt" 2>&1 || { tail -20 "$out/build.txt" >&2; echo "error: the release build failed" >&2; exit 1; }
  cargo test --release --no-run --test it >>"$out/build.txt" 2>&1 || { tail -20 "$out/build.txt" >&2; echo "error: the test build failed" >&2; exit 1; }
fi
if [ ! -x "$bin" ]; then
  if command -v cargo >/dev/null 2>&1; then
    echo "error: $bin not found after cargo's release build (CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-unset})" >&2
  else
    echo "error: $bin not found and there is no cargo to build it" >&2
  fi
  exit 1
fi
testbin() { ls -t "$target"/release/deps/"$1"-* 2>/dev/null | grep -v '\.d$' | head -1; }

# --- adapters ------------------------------------------------------------------------
log "adapters"
"$bin" adapters | tee "$out/adapters.txt" >&2
adapter=$(grep -m1 'chosen' "$out/adapters.txt" | sed 's/^.*chosen: //')
add "adapter (gpu backend)" "${adapter:-none}"
add "f64 shaders" "$(grep -q 'chosen.*SHADER_F64: yes' "$out/adapters.txt" && echo yes || echo no)"

# --- parity and lockstep tests -------------------------------------------------------
log "GPU parity and lockstep tests"
export GPOMCP_REQUIRE_GPU=1
tb=$(testbin it)
for t in gpu lockstep; do
  if [ -n "$tb" ]; then
    if "$tb" "$t::" >"$out/test-$t.txt" 2>&1; then res="pass"; else res="FAIL"; fi
    add "tests/$t.rs" "$res ($(grep -m1 '^test result' "$out/test-$t.txt" | sed 's/test result: //'))"
  else
    add "tests/$t.rs" "not run (no test binary; cargo test --release --no-run)"
  fi
done

# --- rollout throughput --------------------------------------------------------------
# A request is 24 steps: 43,690 requests ≈ 1,048,576 steps.
if [ $quick = 1 ]; then
  batches=1,256,4096; ns=50,200; secs=0.2; be=cpu,gpu
else
  batches=1,256,4096,43690; ns=50,200,1000; secs=1; be=cpu,gpu
fi
log "gpomcp bench --backends $be --batches $batches --n $ns"
"$bin" bench --backends "$be" --batches "$batches" --n "$ns" --min-seconds "$secs" \
  --wave 245 --breakdown-episodes 16 --breakdown-steps 20 | tee "$out/bench.md" >&2
best() { # backend prefix, n -> best steps/s
  awk -F'|' -v b="$1" -v n="$2" 'index($2, b) == 2 && $3+0 == n { if ($6+0 > m) m = $6+0 } END { printf "%.3e", m }' "$out/bench.md"
}
for n in ${ns//,/ }; do
  add "steps/s at n = $n (best batch): CPU all cores / GPU" "$(best cpu "$n") / $(best gpu "$n")"
done
bd=$(grep '^| gpu' "$out/bench.md" | grep 'lockstep\| × ' | tail -1)
[ -n "$bd" ] && add "wave breakdown (16 × 20 steps): upload / device / readback / CPU tree, µs" \
  "$(echo "$bd" | awk -F'|' '{gsub(/ /, ""); print $6 " / " $7 " / " $8 " / " $9}')"

# --- the belief tables: bytes and FLOPs (counted), and one large lockstep batch ---------
log "gpomcp bench --memory"
"$bin" bench --memory --device-memory "${DEVICE_MEMORY:-80GB}" | tee "$out/memory.md" >&2
mem200=$(awk -F'|' '$2+0 == 200 && NF > 10 { gsub(/ /, "", $7); print $7; exit }' "$out/memory.md")
add "device MB per baseline episode at n = 200 (bench --memory)" "${mem200:-?}"
fl200=$(awk -F'|' '$2 ~ /^ 200/ && NF == 10 { gsub(/ /, "", $7); gsub(/ /, "", $3); print $3 " cold solves, table FLOPs " $7 " of before"; exit }' "$out/memory.md")
add "per call at n = 200: cold solves, table FLOPs after / before" "${fl200:-?}"
# The paper's 4,900-episode grid size (245 in --quick), 20 steps each, as one lockstep
# batch on the GPU and on all CPU cores, trajectories compared.
eps=4900
[ $quick = 1 ] && eps=245
log "batch parity: $eps episodes × 20 steps"
if bash scripts/batch-parity.sh "$bin" "$out/batch" "$eps" >"$out/batch.txt" 2>&1; then
  add "$eps × 20-step episodes, one lockstep batch: GPU / CPU (s, peak RSS)" \
    "$(grep '^gpu:' "$out/batch.txt" | sed 's/^gpu: [0-9]* episodes in //; s/ (backend.*//') / $(grep '^cpu:' "$out/batch.txt" | sed 's/^cpu: [0-9]* episodes in //; s/ (backend.*//')"
  add "$eps-episode batch, GPU vs CPU trajectories" "$(tail -1 "$out/batch.txt")"
else
  add "$eps-episode batch" "FAILED (see $out/batch.txt)"
fi

# --- grid search: GPU vs all CPU cores ------------------------------------------------
grid=configs/grid-search-dynamic.toml
if [ $quick = 1 ]; then
  # 2 × 2 curves × 2 seeds of a 30-step episode: the path, not the size.
  sed 's/^steps = .*/steps = 30/; s/^total_simulations = .*/total_simulations = 4500/' \
    "$(dirname "$grid")/$(sed -n 's/^base = "\(.*\)"/\1/p' "$grid")" >"$out/base.toml"
  # Relative data paths in the base config do not matter for the dynamic function.
  printf '[grid_search]\nbase = "%s"\nalpha = [1.0, 6.0]\nbeta = [1.0, 6.0]\nseeds = [0, 1]\nmode = "carry_over"\n' \
    "$out/base.toml" >"$out/grid.toml"
  grid="$out/grid.toml"
fi
for b in gpu cpu; do
  log "grid search ($grid) on $b"
  rm -rf "$out/grid-$b"
  t0=$(date +%s.%N)
  if "$bin" grid-search --config "$grid" --backend "$b" --out "$out/grid-$b" >"$out/grid-$b.txt" 2>&1; then
    t1=$(date +%s.%N)
    add "grid search $(basename "$grid") on $b" "$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }') s"
  else
    add "grid search $(basename "$grid") on $b" "FAILED (see $out/grid-$b.txt)"
  fi
done
if [ -f "$out/grid-gpu/top.md" ] && [ -f "$out/grid-cpu/top.md" ]; then
  if diff -q "$out/grid-gpu/top.md" "$out/grid-cpu/top.md" >/dev/null; then same=identical; else same=differ; fi
  add "grid search top table, GPU vs CPU" "$same"
fi

# --- the table -----------------------------------------------------------------------
echo
echo "## device check ($(date -u +%Y-%m-%d), $(uname -n), $([ $quick = 1 ] && echo quick || echo full))"
echo
echo "| what | result |"
echo "|---|---|"
printf '%s\n' "${row[@]}"
echo
echo "logs in $out"
grep -q FAIL <(printf '%s\n' "${row[@]}") && exit 1
exit 0
