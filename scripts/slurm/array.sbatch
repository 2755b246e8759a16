#!/bin/bash
# One shard of a sweep: task K of an array of N runs `--shard slurm` (K, N from Slurm) and
# resumes its own shard if the task is requeued. Submitted by scripts/slurm/submit.sh, which
# exports VIBROSWEEP (the binary), SWEEP, OUT (the merged CSV) and VIBROSWEEP_ARGS.
#SBATCH --job-name=vibrosweep
#SBATCH --ntasks=1
#SBATCH --requeue
set -euo pipefail
shard="${OUT%.csv}.shard-${SLURM_ARRAY_TASK_ID}-of-${SLURM_ARRAY_TASK_COUNT}.csv"
# shellcheck disable=SC2086 # VIBROSWEEP_ARGS is a list of options
exec "$VIBROSWEEP" run "$SWEEP" --shard slurm --resume --out "$shard" ${VIBROSWEEP_ARGS:-}
