#!/usr/bin/env bash
# Runs the commands whose results a refactor must not change, on the shared recordings, into DIR:
# demo, identify (plain and one composite model on x), attitude on both BROAD trials, allan, convert of
# the ROS 1 bag. Compare two snapshots with scripts/summary-compare.py (timings left out).
#   scripts/summary-snapshot.sh DIR [BINARY]      (BINARY: target/release/mmae)
set -euo pipefail
out=${1:?usage: summary-snapshot.sh DIR [BINARY]}
bin=${2:-target/release/mmae}
data=${MMAE_SHARED_DATA:-../shared/data}
mkdir -p "$out"
run() { local name=$1; shift; echo "== $name: $*" >&2; "$bin" "$@" --out "$out/$name" --force --quiet >"$out/$name.txt" 2>&1 || { echo "failed: $name" >&2; cat "$out/$name.txt" >&2; exit 1; }; }
adis=$data/adis16405/adis16405_imu1_static_100Hz.csv.gz
run demo demo
run identify identify "$adis"
run identify_composite identify "$adis" --model wn+rw+gm --model-axes x
run attitude_02 attitude "$data/broad/broad_02_slow_rotation_B.csv"
run attitude_09 attitude "$data/broad/broad_09_fast_rotation_with_breaks_B.csv"
run allan allan "$adis"
echo "== convert" >&2
"$bin" convert "$data/ros/adis16405_imu1_ros1.bag" --out "$out/convert.csv" --force --quiet
sha256sum "$out/convert.csv" | cut -d' ' -f1 >"$out/convert.sha256"
rm "$out/convert.csv"
