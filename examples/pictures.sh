#!/usr/bin/env bash
# The pictures README.md shows, drawn by the commands of its tour into examples/:
#
#   examples/pictures.sh            # with target/release/gyroscan (cargo build --release)
#   GYROSCAN=gyroscan examples/pictures.sh
#
# The CSVs they are drawn from go to a temporary directory; only the pictures are kept.
set -euo pipefail
cd "$(dirname "$0")/.."
gyroscan=${GYROSCAN:-target/release/gyroscan}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$gyroscan" scan --grid examples/adlambda.toml --out "$tmp/adlambda.csv" --backend cpu --quiet
"$gyroscan" boundary --grid examples/fig7.toml --along lambda --out "$tmp/fig7.boundary.csv" --backend cpu --quiet
"$gyroscan" plot "$tmp/adlambda.csv" --x lambda --y A_d --z class --boundary "$tmp/fig7.boundary.csv" \
    --out examples/adlambda.class.png
"$gyroscan" plot "$tmp/adlambda.csv" --x lambda --y A_d --z sync_error --log \
    --out examples/adlambda.sync_error.png
"$gyroscan" continue --grid examples/fig4.toml --along lambda --png --out "$tmp/fig4.branches.csv" --backend cpu
cp "$tmp/fig4.branches.png" examples/fig4.branches.png
"$gyroscan" trace --grid examples/adlambda.toml --where A_d=0.001 --where lambda=-0.89 \
    --out "$tmp/trace.csv" --picture examples/trace.png
ls -la examples/*.png
