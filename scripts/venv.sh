# Sourced by the scripts that run Python: `use_venv MODULE...` sets $PY to a venv's python3 that imports
# every MODULE (the peers' venv target/peers-venv, as `mmae bench --peers` makes it, or $VENV), creating
# it with those packages from PyPI when it lacks them (saying so).
use_venv() {
    local venv=${VENV:-target/peers-venv}
    local imports
    imports=$(IFS=,; echo "$*")
    if ! "$venv/bin/python3" -c "import $imports" 2>/dev/null; then
        echo "installing $* into $venv (PyPI)" >&2
        [ -x "$venv/bin/python3" ] || python3 -m venv "$venv"
        "$venv/bin/pip" install --quiet "$@"
    fi
    PY="$venv/bin/python3"
}
