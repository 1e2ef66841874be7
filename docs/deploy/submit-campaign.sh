#!/usr/bin/env bash
# Submits a campaign as a Slurm job array of TASKS shards and its merge, chained
# (afterok: the merge runs only if every task succeeded). Prints the two job ids. Extra
# arguments go to every shard (--missions, --samples, --seed). With WAIT=1 it waits for
# the merge to finish (sbatch --wait) and returns its exit status. CPUS_PER_TASK (default
# 2) sets each task's CPUs (its worker threads).
#
#   docs/deploy/submit-campaign.sh OUT 8 --missions 100000
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:?usage: submit-campaign.sh OUT TASKS [campaign flags]}"
tasks="${2:?number of array tasks (shards)}"
shift 2
array=$(sbatch --parsable --array="1-$tasks" --cpus-per-task="${CPUS_PER_TASK:-2}" "$here/campaign.sbatch" "$out" "$@")
echo "array job $array: $tasks shards into $out"
wait_flag=()
[ "${WAIT:-0}" = 1 ] && wait_flag=(--wait)
merge=$(sbatch --parsable "${wait_flag[@]}" --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  "$here/campaign-merge.sbatch" "$out")
echo "merge job $merge (after $array)"
