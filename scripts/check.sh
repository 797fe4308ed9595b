#!/usr/bin/env bash
# The static gates, before the tests: formatting, clippy on every target (warnings are errors; the engine
# also without its GPU feature), the API docs (warnings are errors, so a broken link or an undocumented
# public item of mmae-core fails), and every example run.
#   scripts/check.sh            (CI runs it through README's test command)
# In the release profile, as the tests build: the dependencies' build scripts (SQLite's C sources, among
# them) then run once for the gates and the tests, not once per profile.
set -euo pipefail
cd "$(dirname "$0")/.."
step() { echo "== $*"; "$@"; }
step cargo fmt --all -- --check
step cargo clippy --release --workspace --all-targets -- -D warnings
step cargo clippy --release -p mmae-core --all-targets --no-default-features -- -D warnings
RUSTDOCFLAGS="-D warnings" step cargo doc --release --workspace --no-deps --exclude mmae-python
scripts/examples.sh
