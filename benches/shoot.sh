#!/usr/bin/env bash
# `transient = "shoot"` against the fixed 1000-period transient, back to back: the whole scan's
# wall time (the manifest's `seconds`) and ring-steps, PAIRS pairs per map and backend, medians.
#
#   benches/shoot.sh [BACKENDS] [PAIRS]     # default: "cpu gpu" 5
#
# Maps: the example map (examples/adlambda.toml: N = 3, A_d 32 × λ 64 across λ_c) with
# `transient = "shoot"` and without `transient_periods` and `measure_periods`, as the issue
# measures it; and N = 8 and N = 16 rings (A_d 4 × λ 12 across their λ_c = −0.66274).
# Needs target/release/gyroscan (cargo build --release).
set -euo pipefail
cd "$(dirname "$0")/.."
backends=${1:-cpu gpu}
pairs=${2:-5}
bin=target/release/gyroscan
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

grep -v -E '^(transient_periods|measure_periods)' examples/adlambda.toml \
    | sed 's/^\[integration\]/[integration]\ntransient = "shoot"/' >"$dir/example.shoot.toml"
cp examples/adlambda.toml "$dir/example.fixed.toml"
for n in 8 16; do
    for t in shoot fixed; do
        case $t in
            shoot) key='transient = "shoot"' ;;
            fixed) key='transient_periods = 1000' ;;
        esac
        printf '[model]\nn = %d\nOmega_z = 308.0\n[axes]\nA_d = [5e-4, 1e-3, 1.5e-3, 2e-3]\nlambda = { from = -0.70, to = -0.63, steps = 12 }\n[integration]\n%s\n' \
            "$n" "$key" >"$dir/n$n.$t.toml"
    done
done

printf '%-8s %-8s %12s %12s %8s %10s %10s %8s %s\n' map backend shoot_steps fixed_steps ratio shoot_s fixed_s ratio settled_by
for backend in $backends; do
    for map in example n8 n16; do
        for i in $(seq "$pairs"); do
            for t in shoot fixed; do
                "$bin" scan --grid "$dir/$map.$t.toml" --out "$dir/$map.$t.$i.csv" --backend "$backend" --quiet
            done
        done
        python3 - "$dir" "$map" "$backend" "$pairs" <<'EOF'
import json, statistics, sys
d, m, backend, pairs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
def runs(t):
    return [json.load(open(f"{d}/{m}.{t}.{i}.json")) for i in range(1, pairs + 1)]
s, f = runs("shoot"), runs("fixed")
ss, fs = statistics.median(r["seconds"] for r in s), statistics.median(r["seconds"] for r in f)
by = s[0].get("settled_by") or {}
print(f"{m:8} {backend:8} {s[0]['ring_steps']:12.4g} {f[0]['ring_steps']:12.4g} {s[0]['ring_steps'] / f[0]['ring_steps']:8.3f} "
      f"{ss:10.3f} {fs:10.3f} {ss / fs:8.3f} {by.get('shoot', 0)} shoot, {by.get('integrate', 0)} integrate")
EOF
    done
done
