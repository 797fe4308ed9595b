#!/usr/bin/env bash
# Times `mmae allan` on 1e8 simulated samples (BENCHMARKS.md, "Allan deviation"): a static gyro-only
# record of 1e6 s at 100 Hz (about 6.3 GB of CSV in $DIR, default target/allan-1e8, removed afterwards),
# then the Allan deviation alone (--no-model), with wall time and peak memory from /usr/bin/time.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${DIR:-target/allan-1e8}
mkdir -p "$dir"
bin=target/release/mmae
cargo build --release --quiet
echo "== simulate 1e8 samples (gyro only)"
/usr/bin/time -f "simulate: %e s wall, %M KiB peak" "$bin" simulate --profile static --duration 1000000 --dt 0.01 --gyro-only --force --out "$dir/sim.csv" >/dev/null
ls -l "$dir/sim.csv"
echo "== mmae allan (no model)"
/usr/bin/time -f "allan: %e s wall, %M KiB peak" "$bin" allan "$dir/sim.csv" --no-model --quiet --out "$dir/out" --force | grep -E "samples|times|ARW N"
rm -f "$dir/sim.csv"
