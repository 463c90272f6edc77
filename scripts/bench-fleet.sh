#!/usr/bin/env bash
#! Measures the rollout fleet (results in docs/benchmarks.md): `launcher bench --actors N` for
#! each N, REPEATS times, and prints the median total env steps/s (measured by the launcher after
#! a 3 s warm-up).
#! Usage: scripts/bench-fleet.sh [SECONDS=20] [REPEATS=3] [ACTOR COUNTS...=1 2 4]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
secs="${1:-20}"; reps="${2:-3}"; shift $(( $# < 2 ? $# : 2 )) || true
counts=("$@"); [[ ${#counts[@]} -eq 0 ]] && counts=(1 2 4)
runs="$(mktemp -d /tmp/navfleet-bench.XXXXXX)"
echo "# launcher bench, ${secs} s per run, median of ${reps}; $(nproc) cores; $(date -u +%FT%TZ)"
for n in "${counts[@]}"; do
    rates=()
    for _ in $(seq "$reps"); do
        r=$(target/release/launcher bench --actors "$n" --seconds "$secs" --runs-root "$runs" 2>/dev/null \
            | sed -n 's/^BENCH .*env_steps_per_s=\([0-9]*\).*/\1/p')
        rates+=("$r")
    done
    med=$(printf '%s\n' "${rates[@]}" | sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
    echo "actors=$n median_env_steps_per_s=$med runs=[${rates[*]}]"
done
rm -rf "$runs"
