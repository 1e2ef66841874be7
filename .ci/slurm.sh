#!/usr/bin/env bash
# Issue #27 on a real scheduler: installs Slurm and munge from the distribution's packages
# (if missing), starts a single-node cluster on this machine (munged, slurmctld and slurmd
# on localhost, the configuration in .ci/slurm/slurm.conf.in), submits the campaign as a
# job array of 4 tasks and its merge with docs/deploy/submit-campaign.sh, and the DNN's
# round-0 data likewise with docs/deploy/submit-dnn-training.sh; compares both with one
# process. Skips with the reason (exit 0) where Slurm cannot be installed or started;
# fails where it ran and the results differ.
# Usage: .ci/slurm.sh [campaign binary] [dnn_training binary] (default: the debug builds).
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$PWD"
campaign="$repo/${1:-target/debug/examples/campaign}"
dnn="$repo/${2:-target/debug/examples/dnn_training}"
root="$repo/target/ci_slurm"
state="$root/state"
skip() { echo "Slurm test skipped: $*"; exit 0; }

if ! command -v slurmctld > /dev/null || ! command -v slurmd > /dev/null || ! command -v munged > /dev/null; then
  [ "$(id -u)" = 0 ] || skip "slurm-wlm and munge are not installed and this user cannot install them (not root)"
  command -v apt-get > /dev/null || skip "slurm-wlm and munge are not installed and there is no apt-get here"
  echo "installing slurm-wlm and munge from the distribution's packages"
  export DEBIAN_FRONTEND=noninteractive
  if ! apt-get install -y -qq --no-install-recommends slurm-wlm munge > "$root.apt.log" 2>&1; then
    apt-get update -qq >> "$root.apt.log" 2>&1 || true
    apt-get install -y -qq --no-install-recommends slurm-wlm munge >> "$root.apt.log" 2>&1 \
      || skip "apt-get could not install slurm-wlm and munge (no package registry?): $(tail -1 "$root.apt.log")"
  fi
fi
[ "$(id -u)" = 0 ] || skip "slurmd must run as root to start jobs (this user is $(id -un))"

rm -rf "$root"
mkdir -p "$state/ctld" "$state/spool"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done
  pkill -f "slurmctld -D -f $state/slurm.conf" 2> /dev/null || true
  pkill -f "slurmd -D -f $state/slurm.conf" 2> /dev/null || true
  [ -s "$state/munge/munged.pid" ] && kill "$(cat "$state/munge/munged.pid")" 2> /dev/null || true
}
trap cleanup EXIT

# munge: the package's key (created at install), or a fresh one; its own socket here.
key=/etc/munge/munge.key
if [ ! -s "$key" ]; then
  mkdir -p /etc/munge
  dd if=/dev/urandom bs=1 count=1024 of="$key" 2> /dev/null
fi
chown munge:munge "$key" 2> /dev/null || true
chmod 400 "$key"
mkdir -p "$state/munge"
chown munge:munge "$state/munge" 2> /dev/null || true
socket="$state/munge/munge.socket"
runuser -u munge -- munged --socket="$socket" --pid-file="$state/munge/munged.pid" \
  --log-file="$state/munge/munged.log" --seed-file="$state/munge/seed" --key-file="$key" \
  || skip "munged did not start: $(tail -2 "$state/munge/munged.log" 2> /dev/null)"
munge --socket="$socket" -n | unmunge --socket="$socket" > /dev/null \
  || skip "munge credentials do not verify here"

host=$(hostname -s)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
# Ports away from a system Slurm's 6817/6818.
sed -e "s|@HOST@|$host|g" -e "s|@CPUS@|$(nproc)|" -e "s|@MEM@|$mem|" -e "s|@STATE@|$state|g" \
    -e "s|@PORT@|16817|" -e "s|@DPORT@|16818|" .ci/slurm/slurm.conf.in > "$state/slurm.conf"
echo "AuthInfo=socket=$socket" >> "$state/slurm.conf"
export SLURM_CONF="$state/slurm.conf"
slurmctld -D -f "$SLURM_CONF" > "$state/slurmctld.stdout" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" > "$state/slurmd.stdout" 2>&1 &
pids+=($!)
for _ in $(seq 1 60); do
  [ "$(sinfo -h -o %T 2> /dev/null)" = idle ] && break
  sleep 0.5
done
[ "$(sinfo -h -o %T 2> /dev/null)" = idle ] \
  || skip "the local cluster did not come up: $(tail -3 "$state/slurmctld.log" "$state/slurmd.log" 2> /dev/null | tr '\n' ' ')"
echo "local Slurm cluster up: $(sinfo -h -o '%P %D %T %c CPUs' | tr '\n' ' ')"

# The campaign as an array of 4 tasks and its merge, as a user submits them. MISSIONS and
# SAMPLES (default 1000 and 20) make it a scale measurement (docs/performance.md).
args=(--missions "${MISSIONS:-1000}" --samples "${SAMPLES:-20}" --seed 77)
cd "$root"
t0=$(date +%s.%N)
CAMPAIGN_BIN="$campaign" CPUS_PER_TASK=1 WAIT=1 "$repo/docs/deploy/submit-campaign.sh" "$root/array" 4 "${args[@]}" \
  | tee "$root/submit.txt"
t1=$(date +%s.%N)
# The cluster's own times: the array's first task started to the merge job's end.
array_id=$(awk '/^array job/ { sub(":", "", $3); print $3 }' "$root/submit.txt")
merge_id=$(awk '/^merge job/ { print $3 }' "$root/submit.txt")
stamp() { sed -n "s/^\[\([^]]*\)\] $1.*/\1/p" "$state/slurmctld.log" | head -1; }
started=$(stamp "sched: Allocate JobId=${array_id}_")
ended=$(stamp "_job_complete: JobId=${merge_id} done")
if [ -n "$started" ] && [ -n "$ended" ]; then
  echo "cluster time, first task started to merge done: $(( $(date -d "$ended" +%s%N) / 1000000 - $(date -d "$started" +%s%N) / 1000000 )) ms (${args[*]}, 4 tasks of 1 CPU)"
fi
test -s "$root/array/campaign/campaign.csv" || { echo "the merge job wrote no campaign.csv"; cat "$root"/rov-campaign-merge-*.out; exit 1; }
"$campaign" "${args[@]}" --out "$root/one" > /dev/null 2>&1
cmp "$root/one/campaign/campaign.csv" "$root/array/campaign/campaign.csv"
body() { grep -v -e '^Run time:' -e '^Merged from' "$1"; }
diff <(body "$root/one/campaign/campaign.md") <(body "$root/array/campaign/campaign.md")
printf "Slurm: the campaign as a 4-task array job + merge job equals one process byte for byte (submit to merged %.1f s, with sbatch --wait polling)\n" \
  "$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')"

# The DNN's round-0 data as an array of 4 tasks and its merge (which fits the student).
DNN_TRAINING_BIN="$dnn" CPUS_PER_TASK=1 LAST_ROUND=0 WAIT=1 "$repo/docs/deploy/submit-dnn-training.sh" "$root/dnn" 4
"$dnn" data --round 0 --threads 2 --out "$root/dnn1" > /dev/null 2>&1
"$dnn" merge --round 0 "$root/dnn1" > /dev/null 2>&1
cmp "$root/dnn1/dnn_training/shards/student-round1.json" "$root/dnn/dnn_training/shards/student-round1.json"
echo "Slurm: the DNN's round-0 data as a 4-task array job + merge job: the student fitted on them equals one process's bit for bit"
test "$(squeue -h | wc -l)" = 0 || { echo "jobs left in the queue:"; squeue; exit 1; }
