#!/usr/bin/env bash
# Runs `mmae identify` on one file with two backends and compares the identification JSON field by field
# against the GPU-vs-f64 tolerance of tests/gpu.rs (1e-3 relative on E[Q], E[R]; same MAP).
# Usage: scripts/compare-backends.sh FILE [GRID] [BACKEND_A] [BACKEND_B]
# Default: the ADIS16405 static record, 256x256, cpu vs gpu.
set -euo pipefail
cd "$(dirname "$0")/.."
file=${1:-../shared/data/adis16405/adis16405_imu1_static_100Hz.csv.gz}
grid=${2:-256x256}
a=${3:-cpu}
b=${4:-gpu}
out=${OUT_DIR:-target/compare-backends}
mkdir -p "$out"
cargo build --release --quiet
for be in "$a" "$b"; do
  echo "== mmae identify $file --grid $grid --backend $be"
  /usr/bin/time -f "   %e s wall" ./target/release/mmae identify "$file" --grid "$grid" --backend "$be" --json --quiet >"$out/$be.json"
done
python3 - "$out/$a.json" "$out/$b.json" <<'PY'
import json, sys
A, B = (json.load(open(p))["identification"] for p in sys.argv[1:3])
print(f"{'field':28s} {'A':>24s} {'B':>24s} {'rel diff':>10s}")
worst = 0.0
for k in sorted(A):
    if isinstance(A[k], (int, float)) and not isinstance(A[k], bool):
        d = abs(A[k] - B[k]) / max(abs(A[k]), 1e-300)
        print(f"{k:28s} {A[k]:24.10e} {B[k]:24.10e} {d:10.1e}")
        if k in ("q_hat", "r_hat"):
            worst = max(worst, d)
print("engines:", A["engine"], "|", B["engine"])
same_map = (A["map_q"], A["map_r"]) == (B["map_q"], B["map_r"])
ok = worst < 1e-3 and same_map
print(f"E[Q], E[R] worst relative difference {worst:.1e} (tolerance 1e-3); MAP (Q, R) ({A['map_q']:.4e}, {A['map_r']:.4e}) vs ({B['map_q']:.4e}, {B['map_r']:.4e}):", "OK" if ok else "FAIL")
sys.exit(0 if ok else 1)
PY
