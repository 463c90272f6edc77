#!/usr/bin/env bash
#! Runs `launcher --actors N` for a while and samples the resident memory of the learner and each
#! actor and the run's shared memory in /dev/shm every INTERVAL seconds (the memory figures in
#! docs/benchmarks.md).
#! Usage: scripts/measure-memory.sh [ACTORS=2] [SECONDS=600] [INTERVAL=10] [extra launcher args...]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
actors="${1:-2}"; secs="${2:-600}"; interval="${3:-10}"; shift $(( $# < 3 ? $# : 3 )) || true
runs="$(mktemp -d /tmp/navfleet-mem.XXXXXX)"
target/release/launcher train --actors "$actors" --runs-root "$runs" \
    --set run.max_seconds="$secs" --set run.target_success=0 "$@" > "$runs/launcher.out" 2>&1 &
lpid=$!
sleep 3
run="$(ls -d "$runs"/*/ | head -1)"
prefix="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["prefix"])' "$run/run.json")"
echo "time_s learner_rss_mib actor_rss_mib(max) shm_mib shm_files"
start=$(date +%s)
while kill -0 "$lpid" 2>/dev/null; do
    l=0; a=0
    for p in $(pgrep -f -- "--prefix $prefix" || true); do
        rss=$(awk '/VmRSS/ {print $2}' "/proc/$p/status" 2>/dev/null || echo 0)
        if grep -q "learner" "/proc/$p/comm" 2>/dev/null; then l=$rss; else (( rss > a )) && a=$rss; fi
    done
    shm_kib=$(du -sk /dev/shm/"$prefix"* 2>/dev/null | awk '{s+=$1} END {print s+0}')
    files=$(ls /dev/shm/"$prefix"* 2>/dev/null | wc -l)
    echo "$(( $(date +%s) - start )) $(( l / 1024 )) $(( a / 1024 )) $(( shm_kib / 1024 )) $files"
    sleep "$interval"
done
wait "$lpid" || true
tail -3 "$runs/launcher.out"
