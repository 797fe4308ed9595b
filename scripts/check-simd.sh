#!/usr/bin/env bash
# Shows that the fast CPU engine's tile kernels are vectorised: counts AVX-512 (zmm) and AVX2 (ymm)
# register uses, FMAs and vector divisions in each run-time-dispatched kernel of the release binary.
# (The calls in run_tile_* are the scalar ln of check_converged, run once per tile when P freezes.)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
objdump -d --no-show-raw-insn -C target/release/mmae > target/mmae.asm
for f in run_tile_avx512 tile_sums_avx512 run_tile_avx2 tile_sums_avx2; do
  awk -v f="$f" '$0 ~ "<.*"f".*>:$" {on=1; next} on && /^$/ {on=0} on' target/mmae.asm > target/kernel.asm
  printf '%-18s %5d instructions  zmm %4d  ymm %4d  vfmadd %3d  vdivpd %3d  calls %3d\n' "$f" \
    "$(wc -l < target/kernel.asm)" "$(grep -c zmm target/kernel.asm || true)" "$(grep -c ymm target/kernel.asm || true)" \
    "$(grep -c vfmadd target/kernel.asm || true)" "$(grep -c vdivpd target/kernel.asm || true)" "$(grep -c call target/kernel.asm || true)"
done
