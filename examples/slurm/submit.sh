#!/bin/bash
# Submit a map to Slurm as N shards and the merge that waits for them:
#   examples/slurm/submit.sh GRID N [OUT]      (e.g. submit.sh big.toml 16 big)
# prints the array's job id and the merge's. Extra sbatch options (a partition, --gres=gpu:1,
# a time limit) go in SBATCH_* variables or in the two scripts' #SBATCH lines.
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: $0 GRID N [OUT]" >&2
    exit 2
fi
GRID=$1 SHARDS=$2 OUT=${3:-$(basename "$1" .toml)}
here=$(cd "$(dirname "$0")" && pwd)
array=$(sbatch --parsable --array="0-$((SHARDS - 1))" \
    --export="ALL,GRID=$GRID,OUT=$OUT,SHARDS=$SHARDS" "$here/shards.sbatch")
merge=$(sbatch --parsable --dependency="afterok:${array%%;*}" --export="ALL,OUT=$OUT" \
    "$here/merge.sbatch")
echo "$array $merge"
