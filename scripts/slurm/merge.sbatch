#!/bin/bash
# Joins the shards of scripts/slurm/array.sbatch into OUT once every task has succeeded
# (submitted by scripts/slurm/submit.sh with --dependency=afterok on the array).
#SBATCH --job-name=vibrosweep-merge
#SBATCH --ntasks=1
set -euo pipefail
shards=()
for ((k = 0; k < TASKS; k++)); do shards+=("${OUT%.csv}.shard-$k-of-$TASKS.csv"); done
exec "$VIBROSWEEP" merge "$OUT" "${shards[@]}"
