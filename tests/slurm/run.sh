#!/usr/bin/env bash
# The cluster recipe of docs/cluster.md run under a real Slurm (issue 37): a one-node cluster
# started here (tests/slurm/cluster.sh), and on it, with the scripts of examples/slurm/ that
# the docs show (the same files):
#   1. a job array of 4 shards and the merge that waits for it (submit.sh): the merged CSV and
#      Parquet are the bytes of the unsharded scan;
#   2. the same with one task requeued mid-scan (scontrol requeue): its rerun resumes from its
#      partial file, and the merge is still the same bytes;
#   3. a task that fails (its grid does not parse): Slurm records it FAILED with gyroscan's
#      exit code 2, and the merge, which runs after it anyway, fails naming the missing shard.
# Needs root and Debian's slurmctld, slurmd and munge (installed here when missing). Prints
# "slurm: PASS" or fails with the reason; never passes without having run. Usage:
#   tests/slurm/run.sh [path/to/gyroscan]      (default: target/release/gyroscan)
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
BIN=$(realpath "${1:-target/release/gyroscan}")
fail() { echo "slurm: FAIL: $*" >&2; exit 1; }
[ -x "$BIN" ] || fail "no gyroscan binary at $BIN (cargo build --release)"
[ "$(id -u)" = 0 ] || fail "a one-node Slurm needs root (slurmd runs jobs as their user)"
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    command -v apt-get >/dev/null || fail "slurmctld, slurmd and munge are not installed and there is no apt-get"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurmctld slurmd slurm-client munge >/dev/null \
        || { apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurmctld slurmd slurm-client munge >/dev/null; } \
        || fail "apt-get could not install slurmctld slurmd slurm-client munge"
fi
source tests/slurm/cluster.sh

WORK=$(mktemp -d /tmp/gyroscan-slurm.XXXXXX)
trap 'slurm_stop; rm -rf "$WORK"' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
# The jobs find gyroscan on PATH, as on a cluster where it is installed.
mkdir -p "$WORK/bin"
ln -s "$BIN" "$WORK/bin/gyroscan"
export PATH=$WORK/bin:$PATH
export GYROSCAN_BACKEND=cpu
t0=$(date +%s)
slurm_start "$WORK/slurm" || fail "the one-node cluster did not start (logs above)"
echo "slurm: one-node cluster up ($(sinfo -h -N -o '%N %c CPUs %t')), $(( $(date +%s) - t0 )) s"

GRID=$ROOT/tests/slurm/map.toml
SCRIPTS=$ROOT/examples/slurm
# The reference: the unsharded scan, in both formats.
mkdir -p "$WORK/whole"
(cd "$WORK/whole" && gyroscan scan --grid "$GRID" --out map.csv --quiet \
    && gyroscan scan --grid "$GRID" --out map.parquet --quiet)

same_bytes() { # DIR: the merged tables in DIR are the unsharded scan's
    cmp "$1/map.csv" "$WORK/whole/map.csv" || fail "$1/map.csv differs from the unsharded scan"
    cmp "$1/map.parquet" "$WORK/whole/map.parquet" || fail "$1/map.parquet differs from the unsharded scan"
}
state_of() { # JOB: its state and exit code, as Slurm recorded them
    echo "$(job_field "$1" JobState) $(job_field "$1" ExitCode)"
}

LAP=$(date +%s)
lap() { local now; now=$(date +%s); LAPS="$(( now - LAP )) s"; LAP=$now; }
# 1. The array and its merge.
mkdir -p "$WORK/array" && cd "$WORK/array"
read -r array merge < <(MERGED="map.csv map.parquet" "$SCRIPTS/submit.sh" "$GRID" 4 map)
wait_done "$merge" 300 || fail "the array and its merge did not finish"
for i in 0 1 2 3; do
    [ "$(state_of "${array}_$i")" = "COMPLETED 0:0" ] || fail "task $i: $(state_of "${array}_$i")"
done
[ "$(state_of "$merge")" = "COMPLETED 0:0" ] || fail "merge: $(state_of "$merge"): $(cat gyroscan-merge-*.log)"
same_bytes "$WORK/array"
lap
echo "slurm: 1. array $array of 4 shards and merge $merge (afterok): merged CSV and Parquet = the unsharded scan ($LAPS with the reference scans)"

# 2. One task requeued mid-scan. Small chunks (CHUNK_POINTS) so that it has rows on disk when
# it is stopped; it is requeued once its partial file holds some and before it has finished.
mkdir -p "$WORK/requeue" && cd "$WORK/requeue"
read -r array merge < <(CHUNK_POINTS=8 MERGED="map.csv map.parquet" "$SCRIPTS/submit.sh" "$GRID" 4 map)
task=${array}_1
for _ in $(seq 1 600); do
    partial=$(ls .map.1.csv.partial* 2>/dev/null | head -1 || true)
    if [ -n "$partial" ] && [ "$(wc -l < "$partial")" -gt 9 ]; then
        break
    fi
    sleep 0.1
done
[ -n "$partial" ] || fail "task 1 wrote no partial file to requeue it from: $(state_of "$task")"
[ "$(job_field "$task" JobState)" = RUNNING ] || fail "task 1 was not running when it was to be requeued: $(state_of "$task")"
scontrol requeue "$task"
echo "slurm: 2. requeued task 1 (job $task) with $(( $(wc -l < "$partial") - 1 )) rows on disk"
# Slurm holds a requeued job back (Reason=BeginTime, about two minutes); let it start at
# once, as an administrator may.
for _ in $(seq 1 100); do
    [ "$(job_field "$task" JobState)" = PENDING ] && break
    sleep 0.1
done
scontrol update JobId="$task" StartTime=now
wait_done "$merge" 600 || fail "the requeued array and its merge did not finish"
[ "$(job_field "$task" Restarts)" -ge 1 ] || fail "task 1 was not restarted: $(scontrol show job "$task")"
[ "$(state_of "$task")" = "COMPLETED 0:0" ] || fail "task 1 after its requeue: $(state_of "$task")"
[ "$(state_of "$merge")" = "COMPLETED 0:0" ] || fail "merge: $(state_of "$merge"): $(cat gyroscan-merge-*.log)"
grep -q "SIGTERM" gyroscan-shard-"${array}"_1.log || fail "task 1's log does not say it was stopped: $(cat gyroscan-shard-"${array}"_1.log)"
kept=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["resumed_rows"])' map.1.json)
[ "$kept" -gt 0 ] || fail "task 1's rerun did not resume from its partial file (resumed_rows = $kept)"
same_bytes "$WORK/requeue"
lap
echo "slurm: 2. its rerun kept $kept rows from the partial file; merged CSV and Parquet = the unsharded scan ($LAPS)"

# 3. A task that fails, and the merge that runs after it anyway (afterany).
mkdir -p "$WORK/failed" && cd "$WORK/failed"
printf '[model]\nlamda = -0.9\n' > bad.toml
good=$(sbatch --parsable --array=0,1,3 --export="ALL,GRID=$GRID,OUT=map,SHARDS=4" "$SCRIPTS/shards.sbatch")
bad=$(sbatch --parsable --array=2 --export="ALL,GRID=$WORK/failed/bad.toml,OUT=map,SHARDS=4" "$SCRIPTS/shards.sbatch")
merge=$(sbatch --parsable --dependency="afterany:$good:$bad" --export=ALL,OUT=map "$SCRIPTS/merge.sbatch")
wait_done "$merge" 300 || fail "the failing array and its merge did not finish"
[ "$(state_of "${bad}_2")" = "FAILED 2:0" ] || fail "the task with a bad grid: $(state_of "${bad}_2"), not FAILED 2:0"
id=$(job_field "${bad}_2" JobId)
grep -q "^JobId=$id .*JobState=FAILED.* ExitCode=2:0" "$WORK/slurm/log/jobcomp.log" \
    || fail "the job-completion log does not record job $id FAILED 2:0: $(cat "$WORK/slurm/log/jobcomp.log")"
grep -q "lamda" gyroscan-shard-"${bad}"_2.log || fail "the failed task's log lacks gyroscan's message: $(cat gyroscan-shard-"${bad}"_2.log)"
[ "$(state_of "$merge")" = "FAILED 2:0" ] || fail "the merge without shard 2: $(state_of "$merge"), not FAILED 2:0"
grep -q "shard 2" gyroscan-merge-"$merge".log || fail "the merge's log does not name the missing shard: $(cat gyroscan-merge-"$merge".log)"
[ ! -e map.csv ] || fail "the failed merge wrote map.csv"
lap
echo "slurm: 3. task 2 (bad grid) FAILED 2:0 in Slurm's records; merge FAILED 2:0: $(grep -h 'shard 2' gyroscan-merge-"$merge".log | head -1) ($LAPS)"
echo "slurm: PASS ($(( $(date +%s) - t0 )) s)"
