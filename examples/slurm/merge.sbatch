#!/bin/bash
# The merge of a map's shards into the table of the whole grid: the bytes of an unsharded scan.
# Submitted by submit.sh after the array (--dependency=afterok), or by hand:
#   sbatch --dependency=afterok:ARRAY_JOB_ID --export=ALL,OUT=big merge.sbatch
# Environment: OUT (the shards' prefix, as for shards.sbatch), MERGED (the tables to write,
# separated by spaces; default: OUT.csv; OUT.parquet for Parquet).
# A missing, duplicated, foreign or altered shard fails the job with exit code 2 and a message
# naming it.
#SBATCH --job-name=gyroscan-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=gyroscan-merge-%j.log
set -euo pipefail
: "${OUT:?set OUT to the prefix of the shards: sbatch --export=ALL,OUT=big ...}"
shopt -s nullglob
shards=("$OUT".[0-9]*.csv)
for merged in ${MERGED:-$OUT.csv}; do
    gyroscan merge "${shards[@]}" --out "$merged"
done
