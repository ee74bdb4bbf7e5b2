#!/bin/bash
# The merge of an `isnc reproduce` campaign: after every shard of reproduce-array.sbatch has
# succeeded, load all their cache entries, run whatever is missing and write the figures,
# series/*.csv and summary.md (identical to an unsharded run). Submit it as it is:
#
#   ISNC=/path/to/isnc OUT=/shared/isnc/reproduce SEEDS=200 \
#     sbatch --dependency=afterok:<array job id> reproduce-merge.sbatch
#
# Settings: ISNC, OUT, SEEDS and ISNC_ARGS as for reproduce-array.sbatch, with the same values.
#SBATCH --job-name=isnc-merge
#SBATCH --cpus-per-task=2
#SBATCH --output=isnc-merge-%j.log
set -euo pipefail

ISNC=${ISNC:-isnc}
OUT=${OUT:-/shared/isnc/reproduce}
SEEDS=${SEEDS:-200}
read -r -a extra <<<"${ISNC_ARGS:-}"

export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
echo "reproduce-merge: on $(hostname -s): $ISNC reproduce --seeds $SEEDS --out $OUT ${extra[*]}" >&2
exec "$ISNC" reproduce --seeds "$SEEDS" --out "$OUT" "${extra[@]}"
