#!/usr/bin/env bash
# Runs scripts/spectrum.py (autocorrelation and Welch spectrum per axis) with numpy from the peers' venv
# (target/peers-venv, as `mmae bench --peers` makes it; created here with numpy alone if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${VENV:-target/peers-venv}
if ! "$venv/bin/python3" -c "import numpy" 2>/dev/null; then
    echo "creating $venv with numpy (PyPI)" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet numpy
fi
exec "$venv/bin/python3" scripts/spectrum.py "$@"
