#!/usr/bin/env bash
# The fast tier (a few minutes after a build): formatting, the engine's unit tests and doctests with and
# without its GPU feature, the examples, and the readers' and the application's unit tests. The full suite is README's test
# command (`.ci/run` runs that one).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo test --release -p mmae-core --no-default-features
cargo test --release -p mmae-core --features gpu
cargo test --release -p mmae-io
cargo test --release -p mmae --lib
scripts/examples.sh
