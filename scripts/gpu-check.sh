#!/usr/bin/env bash
# GPU check for a machine with an NVIDIA GPU and its Vulkan driver: the GPU tests with MMAE_REQUIRE_GPU=1
# (a missing adapter fails), then `mmae bench` on cpu and gpu, printing a short table. Sized for < 8 min.
#
#   scripts/gpu-check.sh            build with cargo (if present) and run
#   scripts/gpu-check.sh --prepare  build here and copy the binaries to .gpu-check/ (for a machine without
#                                   Rust: carry .gpu-check and run the script there; it uses them)
#
# Vulkan loader: if `ldconfig -p` shows no libvulkan and .gl/*.deb exist (Debian's libvulkan1 etc., see
# BENCHMARKS.md), they are unpacked first. WGPU_ADAPTER_NAME can pin the adapter (default: the first
# discrete GPU).
set -euo pipefail
cd "$(dirname "$0")/.."
pre=.gpu-check
if [[ "${1:-}" == "--prepare" ]]; then
  cargo build --release --quiet
  mkdir -p "$pre"
  cp target/release/mmae "$pre/"
  for t in gpu fast_cpu shaders; do
    exe=$(cargo test --release --no-run --message-format=json --test "$t" 2>/dev/null | python3 -c 'import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get("reason")=="compiler-artifact" and m.get("executable") and m["target"]["kind"]==["test"]: print(m["executable"])' | tail -1)
    cp "$exe" "$pre/test-$t"
  done
  echo "prepared $pre: $(ls $pre | tr '\n' ' ')"
  exit 0
fi
if ! ldconfig -p 2>/dev/null | grep -q libvulkan && compgen -G ".gl/*.deb" >/dev/null; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
if [[ -z "${VK_DRIVER_FILES:-}" && -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]]; then
  export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
export MMAE_REQUIRE_GPU=1
start=$(date +%s)
if command -v cargo >/dev/null; then
  cargo build --release --quiet
  mmae=target/release/mmae
  timeout 300 cargo test --release --test gpu --test shaders -- --nocapture 2>&1 | grep -E "adapter|hypotheses x|relative|test result|panicked|FAILED" || true
else
  mmae=$pre/mmae
  for t in shaders gpu; do timeout 300 "$pre/test-$t" --nocapture 2>&1 | grep -E "adapter|hypotheses x|relative|test result|panicked|FAILED" || true; done
fi
out=target/gpu-check-bench
mkdir -p target
timeout 240 "$mmae" bench --backends cpu,gpu --n 49,4096,65536,1048576 --budget 1 --block 1000 --out "$out" --force --quiet
echo "gpu-check finished in $(( $(date +%s) - start )) s; bench outputs in $out"
