#!/usr/bin/env bash
#! Installs what building and testing the Python package (python/) needs into the venv of the
#! interpreter given as $1 (scripts/bootstrap-pyenv.sh's): maturin, gymnasium, numpy, pytest.
#
# Pinned to the versions python/ was written and measured against. No PyTorch:
# the package runs policies in Rust. Idempotent: pip is skipped when every pin imports.
set -euo pipefail
PY="${1:?usage: scripts/bootstrap-pydev.sh PYTHON}"
PINS=("maturin==1.16.*" "gymnasium==1.4.*" "numpy==2.*" "pytest==9.*")
if ! "$PY" - >/dev/null 2>&1 <<'CHECK'
import sys
import importlib.metadata as md
want = {"maturin": "1.16.", "gymnasium": "1.4.", "numpy": "2.", "pytest": "9."}
sys.exit(0 if all(md.version(k).startswith(v) for k, v in want.items()) else 1)
CHECK
then
    printf 'bootstrap-pydev: installing %s\n' "${PINS[*]}" >&2
    "$PY" -m pip install --quiet --disable-pip-version-check "${PINS[@]}" >&2 \
        || { echo "bootstrap-pydev: pip install ${PINS[*]} failed" >&2; exit 1; }
fi
