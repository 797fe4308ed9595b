#!/usr/bin/env bash
# The Python package's tests: builds and installs the package (`pip install .`, maturin from PyPI, the
# engine compiled into target/ beside the CLI's) into a venv of its own, target/py-venv, then runs pytest
# on python/tests (docs/python_example.py among them; matplotlib and allantools for it; pandas and dask's
# distributed for the fleet's cluster test). Without Python's venv module or PyPI it prints why (a SKIPPED: line, as the Rust tests
# do) and exits 0; a failing build or test exits non-zero.
# usage: scripts/python-tests.sh [pytest options]
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/py-venv
if ! [ -x "$venv/bin/python3" ] && ! python3 -m venv "$venv" >/dev/null 2>&1; then
    echo "SKIPPED: python tests: python3 -m venv failed (install python3-venv)"
    exit 0
fi
if ! "$venv/bin/python3" -c "import maturin, numpy, pytest, matplotlib, allantools, pandas, distributed" 2>/dev/null; then
    echo "installing maturin, numpy, pytest, matplotlib, allantools, pandas, distributed into $venv (PyPI)"
    if ! "$venv/bin/pip" install --quiet maturin numpy pytest matplotlib allantools pandas distributed; then
        echo "SKIPPED: python tests: cannot install maturin, numpy, pytest, matplotlib, allantools, pandas, distributed from PyPI"
        exit 0
    fi
fi
# the package itself: a failure here is a failure
PATH="$PWD/$venv/bin:$PATH" "$venv/bin/pip" install --quiet --no-build-isolation .
MMAE_BIN="$PWD/target/release/mmae" "$venv/bin/python3" -m pytest python/tests -q "$@"
