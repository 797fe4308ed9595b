#!/usr/bin/env bash
# Runs scripts/spectrum.py (autocorrelation and Welch spectrum per axis) with numpy from the peers' venv
# (scripts/venv.sh: target/peers-venv or $VENV, numpy installed if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
use_venv numpy
exec "$PY" scripts/spectrum.py "$@"
