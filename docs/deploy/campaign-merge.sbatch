#!/usr/bin/env bash
# Merges the shards of a campaign (after its array: --dependency=afterok:<array job id>)
# into OUT/campaign/campaign.csv and campaign.md; fails naming any missing, duplicate or
# foreign shard.
#
#   sbatch --dependency=afterok:1234 docs/deploy/campaign-merge.sbatch OUT
#SBATCH --job-name=rov-campaign-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=rov-campaign-merge-%j.out
set -euo pipefail
out="${1:?usage: campaign-merge.sbatch OUT}"
bin="${CAMPAIGN_BIN:-target/release/examples/campaign}"
exec "$bin" merge "$out"
