#!/usr/bin/env bash
# The outer DNN's training on Slurm: three data rounds as job arrays of TASKS shards, each
# followed by its merge (which fits the next round's student), chained with afterok; the
# last merge writes what `dnn_training` writes in one process. LAST_ROUND=0 stops after
# the imitation data. With WAIT=1 it waits for the last merge. CPUS_PER_TASK (default 2)
# sets each task's CPUs.
#
#   docs/deploy/submit-dnn-training.sh OUT 8
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:?usage: submit-dnn-training.sh OUT TASKS}"
tasks="${2:?number of array tasks per round}"
last="${LAST_ROUND:-2}"
dep=()
for round in $(seq 0 "$last"); do
  array=$(sbatch --parsable "${dep[@]}" --array="1-$tasks" --cpus-per-task="${CPUS_PER_TASK:-2}" "$here/dnn-data.sbatch" "$out" "$round")
  wait_flag=()
  [ "${WAIT:-0}" = 1 ] && [ "$round" = "$last" ] && wait_flag=(--wait)
  merge=$(sbatch --parsable "${wait_flag[@]}" --dependency="afterok:$array" --kill-on-invalid-dep=yes \
    "$here/dnn-merge.sbatch" "$out" "$round")
  echo "round $round: array job $array ($tasks shards), merge job $merge"
  dep=(--dependency="afterok:$merge" --kill-on-invalid-dep=yes)
done
