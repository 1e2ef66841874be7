#!/usr/bin/env bash
# Merges data rounds 0..=ROUND: fits the next round's student, or after round 2 trains the
# widths m = 10, 20, 30, 40 and writes loss.csv and Figs. 4-5 as the one-process run does.
#SBATCH --job-name=rov-dnn-merge
#SBATCH --cpus-per-task=2
#SBATCH --output=rov-dnn-merge-%j.out
set -euo pipefail
out="${1:?usage: dnn-merge.sbatch OUT ROUND}"
round="${2:?data round 0, 1 or 2}"
bin="${DNN_TRAINING_BIN:-target/release/examples/dnn_training}"
exec "$bin" merge --round "$round" "$out"
