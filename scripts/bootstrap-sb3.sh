#!/usr/bin/env bash
#! Creates a separate venv with Stable-Baselines3 and PyTorch (run on the CPU) for the side-by-side
#! comparison (scripts/sb3-compare.py), and prints its interpreter's path. Not part of the tests:
#! navfleet itself never needs PyTorch in Python.
#
# PyPI's torch wheel for Linux is the CUDA build: with its NVIDIA dependencies this venv takes
# about 5 GB (no GPU is needed to run it). The trick scripts/bootstrap-libtorch.sh uses for
# libtorch (dropping the edge to libtorch_cuda.so) does not carry over: the Python extension
# itself links cuDNN and the CUDA runtime.
# Pinned: torch 2.15.0 (the learner's libtorch), stable-baselines3 2.9.2, gymnasium 1.4.
# Location: third_party/sb3env, or $NAVFLEET_SB3_DIR. Idempotent.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DEST="${NAVFLEET_SB3_DIR:-$ROOT/third_party/sb3env}"
log() { printf 'bootstrap-sb3: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }
have() {
    [[ -x "$DEST/bin/python" ]] && "$DEST/bin/python" -c '
import sys, torch, stable_baselines3, gymnasium
sys.exit(0 if torch.__version__.startswith("2.15.0") and stable_baselines3.__version__ == "2.9.2" else 1)' >/dev/null 2>&1
}
if ! have; then
    # The torch wheel is built for CPython 3.11.
    PY311="$(command -v python3.11 || true)"
    [[ -n "$PY311" ]] || die "python3.11 not found (the pinned torch wheel is cp311)"
    rm -rf "$DEST"
    "$PY311" -m venv "$DEST" || die "venv creation failed"
    log "installing torch 2.15.0, stable-baselines3 2.9.2, gymnasium 1.4 (about 5 GB)"
    "$DEST/bin/python" -m pip install --quiet --disable-pip-version-check "torch==2.15.0" \
        "stable-baselines3==2.9.2" "gymnasium==1.4.*" "numpy==2.*" "maturin==1.16.*" \
        || die "pip install failed"
    have || die "the venv does not import torch and stable_baselines3 (see $DEST)"
fi
echo "$DEST/bin/python"
