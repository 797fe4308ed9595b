#!/usr/bin/env bash
# Runs every example of mmae-core (each checks its own result and exits non-zero where it is off); the GPU
# one says so and exits 0 where no adapter opens.
set -euo pipefail
cd "$(dirname "$0")/.."
for f in crates/mmae-core/examples/*.rs; do
    name=$(basename "$f" .rs)
    echo "== example $name"
    cargo run --quiet --release -p mmae-core --features gpu --example "$name"
done
