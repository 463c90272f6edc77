#!/usr/bin/env bash
#! Builds and runs navfleet's fuzz targets (fuzz/, cargo fuzz + libFuzzer, AddressSanitizer).
#!
#! Usage: scripts/fuzz.sh ci [RUNS]                 each target RUNS executions from its corpus (CI)
#!        scripts/fuzz.sh campaign SECONDS [RUNS] [OUT] [TARGET...]
#!                                                 each target (default: all) until RUNS
#!                                                 executions or SECONDS, a summary line per
#!                                                 target appended to OUT (a TSV)
#!        scripts/fuzz.sh run TARGET [libFuzzer args...]
#!
#! Toolchain: the stable toolchain that builds the workspace, with RUSTC_BOOTSTRAP=1 for the
#! `-Z sanitizer` flags cargo fuzz passes. Every machine of this kind has stable; nightly is not
#! guaranteed, and one toolchain means one set of compiler bugs. cargo-fuzz is installed from the
#! crate registry when missing. A crash leaves fuzz/artifacts/TARGET/crash-*: reproduce it with
#! `scripts/fuzz.sh run TARGET fuzz/artifacts/TARGET/crash-...`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export RUSTC_BOOTSTRAP=1
TARGETS=(bridge_frame join_request join_reply transition_batch checkpoint config)

need_cargo_fuzz() {
    if ! cargo fuzz --version >/dev/null 2>&1; then
        echo "fuzz: installing cargo-fuzz from the crate registry"
        cargo install cargo-fuzz --locked --version 0.13.2
    fi
    cargo fuzz --version
    rustc --version
}

# One target: a fresh working corpus seeded from the committed one (so a run never rewrites
# fuzz/corpus), until RUNS executions or SECONDS. Prints libFuzzer's last status line.
one() {
    local t=$1 runs=$2 secs=$3 work
    work=$(mktemp -d)
    local log="$work/log"
    local start=$SECONDS
    if ! cargo fuzz run "$t" "$work" "fuzz/corpus/$t" -- \
        -runs="$runs" -max_total_time="$secs" -timeout=10 -rss_limit_mb=4096 \
        -print_final_stats=1 >"$log" 2>&1; then
        tail -40 "$log"
        echo "fuzz: $t FAILED (artifact in fuzz/artifacts/$t/)"
        if [[ -n "${OUT:-}" ]]; then printf '%s\tFAILED\n' "$t" >>"$OUT"; fi
        rm -rf "$work"
        return 1
    fi
    local done_line execs cov ft
    done_line=$(grep -E '#[0-9]+\s+DONE' "$log" | tail -1 || true)
    execs=$(grep -oE 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -oE '[0-9]+$' || echo "?")
    cov=$(sed -nE 's/.* cov: ([0-9]+) .*/\1/p' <<<"$done_line")
    ft=$(sed -nE 's/.* ft: ([0-9]+) .*/\1/p' <<<"$done_line")
    printf 'fuzz: %-17s %10s executions in %4d s, coverage %s edges, %s features, no crash\n' \
        "$t" "$execs" "$((SECONDS - start))" "${cov:-?}" "${ft:-?}"
    if [[ -n "${OUT:-}" ]]; then
        printf '%s\t%s\t%s\t%s\t%s\n' "$t" "$execs" "$((SECONDS - start))" "${cov:-?}" "${ft:-?}" >>"$OUT"
    fi
    rm -rf "$work"
}

# All in a function, so bash has read the whole script before it runs any of it: editing the
# file during a long campaign cannot change what the running one does next.
main() {
    cmd=${1:-}
    case "$cmd" in
        ci)
            runs=${2:-2000}
            need_cargo_fuzz
            cargo fuzz build
            failed=0
            for t in "${TARGETS[@]}"; do one "$t" "$runs" 120 || failed=1; done
            exit $failed
            ;;
        campaign)
            secs=${2:?seconds per target}
            runs=${3:-10000000}
            OUT=${4:-}
            shift $(( $# < 4 ? $# : 4 ))
            [[ $# -gt 0 ]] && TARGETS=("$@")
            need_cargo_fuzz
            cargo fuzz build
            failed=0
            for t in "${TARGETS[@]}"; do one "$t" "$runs" "$secs" || failed=1; done
            exit $failed
            ;;
        run)
            t=${2:?target}
            shift 2
            need_cargo_fuzz
            cargo fuzz run "$t" "$@"
            ;;
        *)
            sed -n '2,14p' "$0" | sed 's/^#! \{0,1\}//'
            exit 2
            ;;
    esac
}

main "$@"
