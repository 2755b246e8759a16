#!/usr/bin/env bash
# Submit a sweep to Slurm as an array of TASKS shards and a merge job that runs after all of
# them succeeded. Usage:
#   scripts/slurm/submit.sh SWEEP.toml TASKS OUT.csv [run options, e.g. --backend gpu]
# The shards go to OUT.shard-K-of-TASKS.csv, Slurm's logs to OUT.slurm-*.out. VIBROSWEEP names
# the binary (default: vibrosweep on PATH, else this checkout's target/release/vibrosweep);
# extra sbatch options (partition, time, GPUs) via SBATCH_* variables or #SBATCH lines.
# Prints the two job ids; `squeue -j ID` follows them.
set -euo pipefail
if (( $# < 3 )); then
    echo "usage: $0 SWEEP.toml TASKS OUT.csv [run options...]" >&2
    exit 2
fi
sweep=$1 tasks=$2 out=$3
shift 3
here=$(cd "$(dirname "$0")" && pwd)
bin=${VIBROSWEEP:-$(command -v vibrosweep || echo "$here/../../target/release/vibrosweep")}
VIBROSWEEP=$(realpath "$bin") SWEEP=$(realpath "$sweep") OUT=$(realpath -m "$out")
export VIBROSWEEP SWEEP OUT TASKS=$tasks VIBROSWEEP_ARGS="$*"
mkdir -p "$(dirname "$OUT")"
array=$(sbatch --parsable --export=ALL --array="0-$((tasks - 1))" \
    --output="${OUT%.csv}.slurm-%A_%a.out" "$here/array.sbatch" | cut -d';' -f1)
merge=$(sbatch --parsable --export=ALL --dependency="afterok:$array" \
    --output="${OUT%.csv}.slurm-merge-%j.out" "$here/merge.sbatch" | cut -d';' -f1)
echo "$array $merge"
