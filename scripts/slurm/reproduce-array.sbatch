#!/bin/bash
# One shard of an `isnc reproduce` campaign per array task. Submit it as it is:
#
#   ISNC=/path/to/isnc OUT=/shared/isnc/reproduce SEEDS=200 sbatch --array=0-31 reproduce-array.sbatch
#
# The shard count is the array's size (SLURM_ARRAY_TASK_COUNT), so `--shard I/N` always matches
# the array; the ids must run 0..N-1. Then merge with reproduce-merge.sbatch (afterok).
# Settings (environment variables, exported to the job by sbatch):
#   ISNC       the isnc binary, best an absolute path on the shared file system (default: isnc)
#   OUT        the output folder on the shared file system; its cache/ is the shards' meeting point
#   SEEDS      --seeds (default 200)
#   ISNC_ARGS  further arguments for every task and the merge alike, split on spaces
#              (e.g. "--scenarios paper --allocator sdp"); they must be the same in both
#SBATCH --job-name=isnc-shard
#SBATCH --array=0-31
#SBATCH --cpus-per-task=2
#SBATCH --output=isnc-shard-%A_%a.log
set -euo pipefail

ISNC=${ISNC:-isnc}
OUT=${OUT:-/shared/isnc/reproduce}
SEEDS=${SEEDS:-200}
read -r -a extra <<<"${ISNC_ARGS:-}"

if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "reproduce-array: not an array task: submit with sbatch --array=0-<N-1>" >&2
  exit 2
fi
shards=$SLURM_ARRAY_TASK_COUNT
first=${SLURM_ARRAY_TASK_MIN:-} last=${SLURM_ARRAY_TASK_MAX:-}
if [ "$first" != 0 ] || [ "$last" != $((shards - 1)) ]; then
  echo "reproduce-array: the array must be 0-$((shards - 1)) (one task per shard), is $first-$last" \
    "with $shards tasks" >&2
  exit 2
fi

export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
echo "reproduce-array: task $SLURM_ARRAY_TASK_ID of $shards on $(hostname -s): $ISNC reproduce" \
  "--seeds $SEEDS --out $OUT --shard $SLURM_ARRAY_TASK_ID/$shards ${extra[*]}" >&2
exec "$ISNC" reproduce --seeds "$SEEDS" --out "$OUT" --shard "$SLURM_ARRAY_TASK_ID/$shards" "${extra[@]}"
