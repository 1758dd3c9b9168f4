#!/usr/bin/env bash
# The device check: one short run on a machine with a real GPU that gives the numbers the
# README's speed table and GPU sections need, everything under one folder.
#
#   benches/device_check.sh prepare     # here, where cargo and the crates are: builds the
#                                       # binary and the GPU test binaries into target/device/
#                                       # (about 45 MB; carry that folder to the device machine)
#   benches/device_check.sh run [OUT]   # on the device: bench, validate, the GPU tests, into
#                                       # OUT (default: $OUT, else ./device_check)
#
# `run` uses target/device/ when it is there and builds with cargo otherwise (a device machine
# without the crates cannot). Each step has its own time limit; the whole is meant to take
# under 5 minutes on a data-centre GPU. DEVICE_CHECK_RINGS sets the large batch (default 2^20)
# for a try on a slow adapter such as lavapipe.
set -uo pipefail
cd "$(dirname "$0")/.."

prepare() {
    set -e
    mkdir -p target/device
    # The integration tests' binary (tests/suite/, the GPU tests among its modules) by the
    # name cargo gives it, and the binary the tests run (the one `cargo build` makes: every
    # build reads GYROSCAN_INJECT_GPU_FAULT, which some GPU tests set).
    cargo build --release
    cargo test --release --test suite --no-run --message-format=json 2>/dev/null \
        | python3 -c 'import json, shutil, sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "suite":
        shutil.copy(m["executable"], "target/device/suite_tests")'
    cp target/release/gyroscan target/device/gyroscan
    ls -la target/device
}

run() {
    local out="${1:-${OUT:-device_check}}"
    mkdir -p "$out"
    local summary="$out/summary.txt"
    : > "$summary"
    say() { echo "== $*" | tee -a "$summary"; }
    step() { # step NAME SECONDS COMMAND...: run it with a time limit, output to OUT/NAME.txt
        local name=$1 limit=$2
        shift 2
        local t0=$SECONDS
        timeout "$limit" "$@" > "$out/$name.txt" 2>&1
        local rc=$?
        say "$name: exit $rc in $((SECONDS - t0)) s ($*)"
    }
    { date -u; uname -a; nvidia-smi 2>&1 || true; vulkaninfo --summary 2>&1 || true; } > "$out/system.txt"
    local bin=target/device/gyroscan
    if [ ! -x "$bin" ]; then
        step build 600 cargo build --release
        bin=target/release/gyroscan
    fi
    say "binary: $bin"
    # The GPU alone on a batch that fills it (2^20 rings, N = 3, 8, 16), then CPU and GPU side
    # by side on the README's workload.
    step bench_gpu_large 180 "$bin" bench --no-cpu --rings "${DEVICE_CHECK_RINGS:-1048576}" --periods 100 --n 3 --n 8 --n 16 --json
    # The same f32 batch with one GPU batch in flight at a time: what overlapping a batch's
    # upload and read-back with the next batch's work gains (`--in-flight 2`, the default).
    step bench_gpu_serial 180 "$bin" bench --no-cpu --in-flight 1 --rings "${DEVICE_CHECK_RINGS:-1048576}" --periods 100 --n 3 --n 8 --json
    step bench_gpu_large_f64 180 "$bin" bench --no-cpu --precision f64 --rings "${DEVICE_CHECK_RINGS:-1048576}" --periods 100 --n 3 --n 8 --json
    step bench_both 120 "$bin" bench --rings 4096 --periods 100 --json
    # Large rings (N = 64 unrolled on a software adapter, one workgroup per ring from N = 33 on
    # a hardware GPU) on both backends: README's table of gyroscope-steps/s by ring size.
    step bench_sizes 180 "$bin" bench --rings "${DEVICE_CHECK_SIZE_RINGS:-1024}" --periods 40 --n 32 --n 64 --n 256 --n 1024 --json
    # What `--backend auto` measures and chooses here for N = 3 and N = 64 (a fresh cache, kept
    # in OUT/cache/rates.json).
    printf '[model]\nn = 3\n[axes]\nlambda = [-0.9, -0.5]\n[integration]\ntransient_periods = 100\nmeasure_periods = 10\n' > "$out/auto3.toml"
    sed 's/^n = 3$/n = 64/' "$out/auto3.toml" > "$out/auto64.toml"
    for n in 3 64; do
        step "auto_$n" 120 env GYROSCAN_CACHE_DIR="$out/cache" "$bin" scan --grid "$out/auto$n.toml" --out "$out/auto$n.csv"
    done
    step validate_f32 120 "$bin" validate --grid examples/adlambda.toml
    step validate_f64 120 "$bin" validate --grid examples/adlambda.toml --precision f64
    # The GPU tests: the modules gpu:: and gpu_f64:: of the suite.
    if [ -x target/device/suite_tests ]; then
        for t in gpu gpu_f64; do
            step "${t}_tests" 240 env GYROSCAN_BIN="$PWD/$bin" GYROSCAN_REQUIRE_GPU=1 target/device/suite_tests "${t}::"
        done
    else
        step gpu_tests 600 env GYROSCAN_REQUIRE_GPU=1 cargo test --release --test suite -- gpu::  gpu_f64::
    fi

}

case "${1:-}" in
    prepare) prepare ;;
    run) shift; run "$@" ;;
    *) echo "usage: benches/device_check.sh prepare | run [OUT]" >&2; exit 2 ;;
esac
