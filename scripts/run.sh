#!/usr/bin/env bash
#! Sets up everything a fresh machine lacks (libtorch), builds in release mode and runs the main
#! job: `launcher --actors 2` on the embedded default config. Extra arguments go to the launcher.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/bootstrap-libtorch.sh
cargo build --release --workspace --bins --locked
if [[ $# -eq 0 ]]; then set -- --actors 2; fi
exec target/release/launcher "$@"
