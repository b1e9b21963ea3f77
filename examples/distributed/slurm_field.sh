#!/usr/bin/env bash
# A cand-gpu field in N parts as a Slurm job array: one part per array task, after one job
# that writes the store's metadata. Every task needs only the model file and the store's
# directory on a shared file system; a task that fails or is preempted is simply resubmitted
# (parts are idempotent), and `cand-gpu check-store` names the parts still missing.
#
#   MODEL=examples/gyroid.toml CELLS=1 RES=1024 PARTS=16 OUT=$PWD/gyroid.zarr \
#       examples/distributed/slurm_field.sh            # submits: init, then the array
#   cand-gpu check-store $OUT --parts 16               # when the array is done
#
# Print each part's memory and disk first with `cand-gpu parts ... --parts N`, and give the
# memory to sbatch (--mem) with some room.
set -euo pipefail

: "${MODEL:?set MODEL to the model file}"
: "${OUT:?set OUT to the store (a path ending in .zarr, on a shared file system)}"
CELLS=${CELLS:-1}
RES=${RES:-256}
PARTS=${PARTS:-8}
TILE_MIB=${TILE_MIB:-64}
MEM=${MEM:-2G}
CAND=${CAND:-cand-gpu}
MODEL=$(realpath "$MODEL")
ARGS=("$MODEL" --cells "$CELLS" --res "$RES" --tile-mib "$TILE_MIB" -o "$OUT")

"$CAND" parts "${ARGS[@]}" --parts "$PARTS" >/dev/null # refuses a bad split before submitting

init=$(sbatch --parsable --job-name=field-init --mem=256M --wrap "$CAND eval $(printf '%q ' "${ARGS[@]}") --init")
sbatch --dependency=afterok:"$init" --job-name=field-part --array=1-"$PARTS" --mem="$MEM" \
    --requeue --wrap "$CAND eval $(printf '%q ' "${ARGS[@]}") --part \${SLURM_ARRAY_TASK_ID}/$PARTS -q --backend auto"
echo "submitted: init $init, then parts 1-$PARTS; check with: $CAND check-store $OUT --parts $PARTS"
