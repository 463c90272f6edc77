#!/usr/bin/env bash
#! Sets up everything a fresh machine lacks (libtorch, a Python venv with tensorboard), builds
#! every binary, and runs the whole test suite. This is the README's test command; .ci/run calls it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
# Reports generated from data files must match them (python3's standard library only).
python3 scripts/lidar-report.py --check
# The point-pairs report likewise (scripts/pointpairs-report.py).
python3 scripts/pointpairs-report.py --check
# The agents report likewise (scripts/agents-report.py).
python3 scripts/agents-report.py --check
bash scripts/bootstrap-libtorch.sh
# The TensorBoard tests read event files back with the real `tensorboard` package from this venv.
NAVFLEET_TEST_PYTHON="$(bash scripts/bootstrap-pyenv.sh)"
export NAVFLEET_TEST_PYTHON
# Multi-process tests spawn the workspace's binaries (learner, actor, launcher), so build them all
# first; `cargo test` alone only builds binaries of packages with integration tests.
cargo build --workspace --bins --locked
cargo test --workspace --locked "$@"
# The Python package (python/): maturin, gymnasium and pytest in the same venv, an editable debug
# build of the extension (it shares target/debug with the build above), then its tests, which
# spawn the binaries built above.
bash scripts/bootstrap-pydev.sh "$NAVFLEET_TEST_PYTHON"
VIRTUAL_ENV="$(dirname "$(dirname "$NAVFLEET_TEST_PYTHON")")" \
    "$(dirname "$NAVFLEET_TEST_PYTHON")/maturin" develop --quiet -m python/Cargo.toml
(cd python && "$NAVFLEET_TEST_PYTHON" -m pytest -q tests)
