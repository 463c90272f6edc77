#!/usr/bin/env bash
#! Assembles the CPU-only libtorch 2.15.0 that tch 0.27 needs from PyPI wheels into third_party/libtorch.
#
# Why: tch 0.27 (torch-sys 0.27) requires PyTorch 2.15.0 exactly, the PyTorch download site is not
# reachable from our machines, and the PyPI wheel is a CUDA build. We keep only the CPU parts
# (libtorch_cpu, libc10, libtorch, libgomp) plus the two tiny CUDA runtime libraries that
# libtorch_cpu.so NEEDs (no GPU is needed for them to load), and drop libtorch_cuda.so from
# libtorch.so's NEEDED list with patchelf. Result: about 500 MB instead of several GB.
#
# Idempotent: when third_party/libtorch/.complete names the pinned version, it does nothing.
# The wheels are verified against pinned sha256 sums before anything is extracted.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DEST="${NAVFLEET_LIBTORCH_DIR:-$ROOT/third_party/libtorch}"
STAMP="torch-2.15.0-cpu-from-pypi-v1"

TORCH_WHL="torch-2.15.0-cp311-cp311-manylinux_2_28_x86_64.whl"
TORCH_SHA="48c2d861134c0b5697c7602cb5ffa68f62a2989fdcd1717e593356f67996ca1e"
CUDART_WHL="nvidia_cuda_runtime-13.2.86-py3-none-manylinux2014_x86_64.manylinux_2_17_x86_64.whl"
CUDART_SHA="3498247680dfddce31bad102af7e3e26fc795342a3cac64722bb0fa95e7f60f0"
CUPTI_WHL="nvidia_cuda_cupti-13.2.86-py3-none-manylinux_2_25_x86_64.whl"
CUPTI_SHA="8fa29f15dd8336181f961764d9d95236fc6b931dd0c8fcf8cd70aab0c310b586"

log() { printf 'bootstrap-libtorch: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

if [[ -f "$DEST/.complete" && "$(cat "$DEST/.complete")" == "$STAMP" \
      && -f "$DEST/lib/libtorch_cpu.so" && -d "$DEST/include/torch" ]]; then
    exit 0
fi

[[ "$(uname -m)" == "x86_64" && "$(uname -s)" == "Linux" ]] \
    || die "only x86_64 Linux is supported (the pinned wheels are x86_64 manylinux); got $(uname -s) $(uname -m)"

need_apt=()
command -v patchelf >/dev/null 2>&1 || need_apt+=(patchelf)
command -v unzip >/dev/null 2>&1 || need_apt+=(unzip)
command -v sha256sum >/dev/null 2>&1 || need_apt+=(coreutils)
if ! command -v python3 >/dev/null 2>&1; then need_apt+=(python3 python3-pip);
elif ! python3 -m pip --version >/dev/null 2>&1; then need_apt+=(python3-pip); fi
if ((${#need_apt[@]})); then
    command -v apt-get >/dev/null 2>&1 || die "missing ${need_apt[*]} and no apt-get to install them"
    SUDO=""; [[ "$(id -u)" != 0 ]] && SUDO="sudo"
    log "installing ${need_apt[*]} from Debian"
    $SUDO apt-get update -qq >/dev/null || die "apt-get update failed"
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null \
        || die "apt-get install ${need_apt[*]} failed"
fi

WHEELS="$ROOT/third_party/.wheels"
mkdir -p "$WHEELS"

verify() { # file sha -> 0 if the file exists and matches
    [[ -f "$1" ]] && [[ "$(sha256sum "$1" | cut -d' ' -f1)" == "$2" ]]
}

fetch() { # spec wheel sha
    local spec="$1" whl="$2" sha="$3"
    if verify "$WHEELS/$whl" "$sha"; then return 0; fi
    rm -f "$WHEELS/$whl"
    log "downloading $spec from PyPI"
    # --platform/--python-version pin the exact wheel whatever Python runs this script.
    python3 -m pip download --quiet --no-deps --only-binary=:all: \
        --python-version 3.11 --implementation cp --abi cp311 --abi abi3 --abi none \
        --platform manylinux_2_28_x86_64 --platform manylinux_2_25_x86_64 \
        --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
        -d "$WHEELS" "$spec" \
        || die "pip download of $spec failed (is PyPI reachable? proxy settings?)"
    [[ -f "$WHEELS/$whl" ]] || die "pip download of $spec did not produce $whl (got: $(ls "$WHEELS"))"
    verify "$WHEELS/$whl" "$sha" \
        || die "sha256 mismatch for $whl: expected $sha, got $(sha256sum "$WHEELS/$whl" | cut -d' ' -f1)"
}

fetch "torch==2.15.0" "$TORCH_WHL" "$TORCH_SHA"
fetch "nvidia-cuda-runtime==13.2.86" "$CUDART_WHL" "$CUDART_SHA"
fetch "nvidia-cuda-cupti==13.2.86" "$CUPTI_WHL" "$CUPTI_SHA"

TMP="$(mktemp -d "$ROOT/third_party/.extract.XXXXXX")"
trap 'rm -rf "$TMP"' EXIT
log "extracting the CPU parts"
unzip -q "$WHEELS/$TORCH_WHL" 'torch/include/*' 'torch/lib/libtorch_cpu.so' 'torch/lib/libc10.so' \
    'torch/lib/libtorch.so' 'torch/lib/libgomp*' -d "$TMP/torch" || die "unzip of $TORCH_WHL failed"
unzip -q "$WHEELS/$CUDART_WHL" 'nvidia/*/lib/libcudart.so*' -d "$TMP/cudart" || die "unzip of $CUDART_WHL failed"
unzip -q "$WHEELS/$CUPTI_WHL" 'nvidia/*/lib/libcupti.so*' -d "$TMP/cupti" || die "unzip of $CUPTI_WHL failed"

STAGE="$TMP/libtorch"
mkdir -p "$STAGE/lib"
mv "$TMP/torch/torch/include" "$STAGE/include"
mv "$TMP"/torch/torch/lib/* "$STAGE/lib/"
find "$TMP/cudart" "$TMP/cupti" -name 'lib*.so*' -exec mv {} "$STAGE/lib/" \;
[[ -f "$STAGE/lib/libcudart.so.13" && -f "$STAGE/lib/libcupti.so.13" ]] \
    || die "CUDA runtime libraries not found in the nvidia wheels (got: $(ls "$STAGE/lib"))"
# libtorch.so is a thin wrapper that NEEDs libtorch_cuda.so (520 MB + cuDNN...): drop that edge.
patchelf --remove-needed libtorch_cuda.so "$STAGE/lib/libtorch.so" || die "patchelf failed"
echo "$STAMP" > "$STAGE/.complete"

rm -rf "$DEST"
mkdir -p "$(dirname "$DEST")"
mv "$STAGE" "$DEST"
rm -rf "$WHEELS"
log "libtorch ready in $DEST ($(du -sh "$DEST" | cut -f1))"
