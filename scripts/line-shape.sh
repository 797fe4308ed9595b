#!/usr/bin/env bash
# Runs scripts/line-shape.py (which spectral-line shape an axis' short-tau Allan deviation needs) with
# numpy and scipy from the peers' venv (scripts/venv.sh: target/peers-venv or $VENV, installed if missing).
# Usage: scripts/line-shape.sh FILE AXIS [DT] [FMIN]
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
use_venv numpy scipy
exec "$PY" scripts/line-shape.py "$@"
