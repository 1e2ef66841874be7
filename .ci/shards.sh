#!/usr/bin/env bash
# Issue #27, as separate processes: a campaign run as 1, 3 and 8 shard processes and merged
# is byte for byte the campaign of one process (campaign.csv and campaign.md, run-time line
# aside); a shard killed half-way leaves nothing a merge would take (the merge names it),
# and re-running the job skips the complete shards and completes the killed one.
# Usage: .ci/shards.sh [campaign binary] (default: the debug build of the example).
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/debug/examples/campaign}"
root=target/ci_shards
rm -rf "$root"
args=(--missions 1000 --samples 20 --seed 77)
# The run-time line is the last line of campaign.md: "Run time: ..." or "Merged from ...".
body() { grep -v -e '^Run time:' -e '^Merged from' "$1"; }

"$bin" "${args[@]}" --out "$root/one" > /dev/null 2>&1
for n in 1 3 8; do
  pids=()
  for k in $(seq 1 "$n"); do
    "$bin" "${args[@]}" --threads 1 --shard "$k/$n" --out "$root/n$n" > /dev/null 2>&1 &
    pids+=($!)
  done
  for p in "${pids[@]}"; do wait "$p"; done
  "$bin" merge "$root/n$n" > /dev/null 2>&1
  cmp "$root/one/campaign/campaign.csv" "$root/n$n/campaign/campaign.csv"
  diff <(body "$root/one/campaign/campaign.md") <(body "$root/n$n/campaign/campaign.md")
  echo "$n shard processes merged: campaign.csv and campaign.md equal one process's"
done

# Kill shard 2 of 4 half-way (once it has started its rows file), after the others ran.
dir="$root/killed/campaign/shards"
for k in 1 3 4; do "$bin" "${args[@]}" --shard "$k/4" --out "$root/killed" > /dev/null 2>&1; done
"$bin" "${args[@]}" --threads 1 --shard 2/4 --out "$root/killed" > /dev/null 2>&1 &
victim=$!
for _ in $(seq 1 400); do
  compgen -G "$dir/shard-0002-of-0004.csv.tmp-*" > /dev/null && break
  sleep 0.02
done
kill -9 "$victim"
wait "$victim" 2> /dev/null || true
test ! -e "$dir/shard-0002-of-0004.summary.toml" \
  || { echo "the killed shard finished before it was killed; the test did not test"; exit 1; }
if "$bin" merge "$root/killed" > "$root/merge.txt" 2>&1; then
  echo "merge took a job with a killed shard"; exit 1
fi
grep -q "missing shard 2 of 4" "$root/merge.txt" \
  || { echo "merge did not name the killed shard:"; cat "$root/merge.txt"; exit 1; }
# Re-run the whole job: 1, 3, 4 are skipped, 2 runs; the merge equals one process again.
skipped=0
for k in 1 2 3 4; do
  out=$("$bin" "${args[@]}" --shard "$k/4" --out "$root/killed" 2>&1)
  case "$out" in *"not run again"*) skipped=$((skipped + 1)) ;; esac
done
test "$skipped" = 3 || { echo "re-run skipped $skipped complete shards, expected 3"; exit 1; }
compgen -G "$dir/*.tmp-*" > /dev/null && { echo "the killed shard's temporary was left"; exit 1; }
"$bin" merge "$root/killed" > /dev/null 2>&1
cmp "$root/one/campaign/campaign.csv" "$root/killed/campaign/campaign.csv"
echo "a killed shard is named missing by merge; the re-run skipped 3 complete shards and the merge equals one process"

# Training data: round 0 of the DNN's data as 4 shard processes, merged and fitted, gives
# the student of one process (its JSON round-trips every bit of every weight).
tbin="${2:-target/debug/examples/dnn_training}"
for n in 1 4; do
  pids=()
  for k in $(seq 1 "$n"); do
    "$tbin" data --round 0 --shard "$k/$n" --threads 1 --out "$root/data$n" > /dev/null 2>&1 &
    pids+=($!)
  done
  for p in "${pids[@]}"; do wait "$p"; done
  "$tbin" merge --round 0 "$root/data$n" > /dev/null 2>&1
done
cmp "$root/data1/dnn_training/shards/student-round1.json" "$root/data4/dnn_training/shards/student-round1.json"
echo "DNN data round 0 as 4 shard processes: the student fitted on the merged data equals one process's bit for bit (the data themselves: crates/dual-loop/tests/shards.rs)"
