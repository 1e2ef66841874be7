#!/usr/bin/env bash
# One shard of one data round of the outer DNN's training (examples/dnn_training.rs) per
# Slurm array task; rounds 1 and 2 need the student the previous round's merge wrote to
# OUT/dnn_training/shards/. submit-dnn-training.sh chains the three rounds and merges.
#
#   sbatch --array=1-8 docs/deploy/dnn-data.sbatch OUT 0
#SBATCH --job-name=rov-dnn-data
#SBATCH --array=1-8
#SBATCH --cpus-per-task=2
#SBATCH --output=rov-dnn-data-%A_%a.out
set -euo pipefail
out="${1:?usage: dnn-data.sbatch OUT ROUND}"
round="${2:?data round 0, 1 or 2}"
bin="${DNN_TRAINING_BIN:-target/release/examples/dnn_training}"
exec "$bin" data --round "$round" --threads "${SLURM_CPUS_PER_TASK:-1}" --out "$out"
