#!/usr/bin/env bash
# Runs `mmae identify` on one file with two backends and compares the identification JSON field by field
# against the GPU-vs-f64 tolerance of tests/gpu.rs: 1e-3 relative on E[Q] and E[R], and the MAP within one
# grid step. (The tests require the very same MAP where it is unambiguous; on a data-chosen grid finer than
# the posterior, neighbouring points hold nearly equal weight - on ADIS16405 at 256x256 the MAP holds 6e-4 and
# its neighbours within 7% of that - so f32 rounding may pick the neighbour.)
# COMPARE_ONLY=1 re-compares the JSON files of an earlier run.
# Usage: scripts/compare-backends.sh FILE [GRID] [BACKEND_A] [BACKEND_B]
# Default: the ADIS16405 static record, 256x256, reference (f64 oracle) vs gpu.
set -euo pipefail
cd "$(dirname "$0")/.."
file=${1:-../shared/data/adis16405/adis16405_imu1_static_100Hz.csv.gz}
grid=${2:-256x256}
a=${3:-reference}
b=${4:-gpu}
out=${OUT_DIR:-target/compare-backends}
mkdir -p "$out"
cargo build --release --quiet
for be in "$a" "$b"; do
  [[ "${COMPARE_ONLY:-}" == 1 ]] && break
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
import math
steps = []
for ax, (lo, hi), n in (("q", A["grid"]["q_range"], A["grid"]["shape"][0]), ("r", A["grid"]["r_range"], A["grid"]["shape"][1])):
    step = math.log(hi / lo) / (n - 1)
    steps.append(abs(math.log(A["map_" + ax] / B["map_" + ax])) / step)
same_map = all(s <= 1.01 for s in steps)
print(f"MAP apart by {steps[0]:.2f} grid steps in Q, {steps[1]:.2f} in R; MAP p {A['map_p']:.3e} vs {B['map_p']:.3e}")
ok = worst < 1e-3 and same_map
print(f"E[Q], E[R] worst relative difference {worst:.1e} (tolerance 1e-3); MAP (Q, R) ({A['map_q']:.4e}, {A['map_r']:.4e}) vs ({B['map_q']:.4e}, {B['map_r']:.4e}):", "OK" if ok else "FAIL")
sys.exit(0 if ok else 1)
PY
