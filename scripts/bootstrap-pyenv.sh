#!/usr/bin/env bash
#! Creates the Python venv the tests use to read TensorBoard event files with the real
#! `tensorboard` package (tests/python/check_tb.py) and to run exported ONNX policies in
#! onnxruntime (tests/python/check_onnx.py), and prints its interpreter's path.
#
# Pinned to tensorboard 2.21.*: tbparse would pull 2.22, and the checker is written against 2.21's
# EventAccumulator. onnxruntime 1.32.* and onnx 1.23.* (its checker) are the versions the export
# was written against. Idempotent: when the venv already
# imports every pinned version, pip is skipped; a venv that lacks one is rebuilt.
# Location: third_party/pyenv (beside libtorch), or $NAVFLEET_PYENV_DIR.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DEST="${NAVFLEET_PYENV_DIR:-$ROOT/third_party/pyenv}"
PINS=("tensorboard==2.21.*" "onnxruntime==1.32.*" "onnx==1.23.*")

log() { printf 'bootstrap-pyenv: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

have() { # -> 0 if the venv imports tensorboard 2.21, onnxruntime 1.32 and onnx 1.23
    [[ -x "$DEST/bin/python" ]] && "$DEST/bin/python" -c '
import sys
import onnx, onnxruntime, tensorboard
ok = (tensorboard.__version__.startswith("2.21.") and onnxruntime.__version__.startswith("1.32.")
      and onnx.__version__.startswith("1.23."))
sys.exit(0 if ok else 1)' >/dev/null 2>&1
}

if ! have; then
    command -v python3 >/dev/null 2>&1 || die "python3 not found (scripts/bootstrap-libtorch.sh installs it)"
    if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' >/dev/null 2>&1; then
        command -v apt-get >/dev/null 2>&1 || die "python3 lacks venv/ensurepip and there is no apt-get"
        SUDO=""; [[ "$(id -u)" != 0 ]] && SUDO="sudo"
        log "installing python3-venv from Debian"
        $SUDO apt-get update -qq >/dev/null || die "apt-get update failed"
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq python3-venv >/dev/null \
            || die "apt-get install python3-venv failed"
    fi
    log "creating $DEST with ${PINS[*]}"
    rm -rf "$DEST"
    python3 -m venv "$DEST" || die "python3 -m venv $DEST failed"
    "$DEST/bin/python" -m pip install --quiet --disable-pip-version-check "${PINS[@]}" >&2 \
        || die "pip install ${PINS[*]} failed"
    have || die "$DEST does not import ${PINS[*]} after installing them"
fi
echo "$DEST/bin/python"
