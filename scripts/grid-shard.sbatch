#!/bin/bash
# One shard of a gpomcp grid search per Slurm array task:
#   sbatch --array=0-$((N-1)) scripts/grid-shard.sbatch CONFIG OUTDIR [GPOMCP]
# then: gpomcp merge --out OUTDIR/merged OUTDIR/shard-*
# A sweep file (top-level `[grid]` table) runs as `gpomcp sweep`, a `[grid_search]` file
# as `gpomcp grid-search`: both shard and merge the same way.
#SBATCH --job-name=gpomcp-grid
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
config=$1
out=$2
gpomcp=${3:-gpomcp}
command=grid-search
if grep -q '^\[grid\]' "$config"; then
  command=sweep
fi
"$gpomcp" "$command" --config "$config" --out "$out/shard-$SLURM_ARRAY_TASK_ID" \
  --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" --backend cpu --threads 1 --resume
