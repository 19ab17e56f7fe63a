#!/bin/bash
# One shard of a gpomcp grid search per Slurm array task:
#   sbatch --array=0-$((N-1)) scripts/grid-shard.sbatch CONFIG OUTDIR [GPOMCP]
# then: gpomcp merge --out OUTDIR/merged OUTDIR/shard-*
#SBATCH --job-name=gpomcp-grid
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
config=$1
out=$2
gpomcp=${3:-gpomcp}
"$gpomcp" grid-search --config "$config" --out "$out/shard-$SLURM_ARRAY_TASK_ID" \
  --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" --backend cpu --threads 1 --resume
