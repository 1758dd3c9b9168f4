#!/bin/bash
# One shard of a map per array task: `gyroscan scan --shard I/N --resume`, so that a task that
# is preempted, requeued or restarted after a node failure goes on from its partial file.
# Submit the shards and their merge with submit.sh beside this file, or by hand:
#   sbatch --array=0-15 --export=ALL,GRID=big.toml,OUT=big shards.sbatch
# Environment: GRID (the grid file), OUT (the shards are OUT.I.csv; default: the grid's name),
# SHARDS (N; default: the array's highest index + 1), CHUNK_POINTS (points per checkpoint;
# default gyroscan's, about 5e8 ring-steps of work), GYROSCAN_BACKEND (auto, cpu or gpu).
# On a GPU partition add --gres=gpu:1 (one shard per GPU); on CPUs, --cpus-per-task=K.
#SBATCH --job-name=gyroscan-shard
#SBATCH --cpus-per-task=1
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=gyroscan-shard-%A_%a.log
set -euo pipefail
: "${GRID:?set GRID to the grid file: sbatch --export=ALL,GRID=big.toml ...}"
OUT=${OUT:-$(basename "$GRID" .toml)}
SHARDS=${SHARDS:-$((SLURM_ARRAY_TASK_MAX + 1))}
I=$SLURM_ARRAY_TASK_ID
# exec: gyroscan is the job's process, so Slurm's SIGTERM (scancel, requeue, preemption, the
# time limit) reaches it; it stops after the chunk in flight, its rows kept for --resume.
exec gyroscan scan --grid "$GRID" --out "$OUT.$I.csv" --shard "$I/$SHARDS" --resume \
    --threads "${SLURM_CPUS_PER_TASK:-1}" ${CHUNK_POINTS:+--chunk-points "$CHUNK_POINTS"} \
    --progress-interval 30
