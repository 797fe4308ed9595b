#!/usr/bin/env bash
# The static gates, before the tests: formatting, clippy on every target (warnings are errors; the engine
# also without its GPU feature), the API docs (warnings are errors, so a broken link or an undocumented
# public item of mmae-core fails), and every example run.
#   scripts/check.sh            (CI runs it through README's test command)
set -euo pipefail
cd "$(dirname "$0")/.."
step() { echo "== $*"; "$@"; }
step cargo fmt --all -- --check
step cargo clippy --workspace --all-targets -- -D warnings
step cargo clippy -p mmae-core --all-targets --no-default-features -- -D warnings
RUSTDOCFLAGS="-D warnings" step cargo doc --workspace --no-deps --exclude mmae-python
scripts/examples.sh
