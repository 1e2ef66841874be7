#!/usr/bin/env bash
# One shard of the robustness campaign per Slurm array task. Each task finds its shard in
# SLURM_ARRAY_TASK_ID / _MIN / _MAX (task MIN is shard 1 of MAX - MIN + 1) and writes
# OUT/campaign/shards/shard-K-of-N.{csv,summary.toml} atomically; a task whose shard is
# complete in OUT exits at once, so resubmitting the array resumes a job. Merge afterwards
# with campaign-merge.sbatch (submit-campaign.sh chains the two).
#
#   sbatch --array=1-8 docs/deploy/campaign.sbatch OUT --missions 100000
#
# OUT must be a folder every node sees (a shared file system). The binary is built once
# beforehand (`cargo build --release --example campaign`); CAMPAIGN_BIN overrides its path.
#SBATCH --job-name=rov-campaign
#SBATCH --array=1-8
#SBATCH --cpus-per-task=2
#SBATCH --output=rov-campaign-%A_%a.out
set -euo pipefail
out="${1:?usage: campaign.sbatch OUT [campaign flags: --missions N --samples N --seed S]}"
shift
bin="${CAMPAIGN_BIN:-target/release/examples/campaign}"
exec "$bin" --threads "${SLURM_CPUS_PER_TASK:-1}" --out "$out" "$@"
