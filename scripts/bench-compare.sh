#!/usr/bin/env bash
#! Compares two builds of navfleet on the figures of docs/benchmarks.md (simulation, learner,
#! rollout fleet, time to solve the default run), interleaving the builds round by round so that
#! the shared machine's load drifts over both alike. Each build is a folder holding the release
#! binaries sim-bench, learner-bench, launcher, learner and actor, and forward-bench if the build
#! has it (e.g. copied out of target/release after building each revision). Use an even number of
#! rounds: each build goes first in half of them.
#! Usage: scripts/bench-compare.sh OLD_BIN_DIR NEW_BIN_DIR [ROUNDS=4]
#! Prints one line per measurement, then the medians per build; run from the repository root
#! (sim-bench reads configs/).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
old="${1:?old bin dir}"; new="${2:?new bin dir}"; rounds="${3:-4}"
work="$(mktemp -d /tmp/navfleet-compare.XXXXXX)"
trap 'rm -rf "$work"' EXIT
log="$work/results.tsv"
echo "# bench-compare: $old vs $new, $rounds rounds; $(nproc) cores; $(date -u +%FT%TZ)"
# The CPU and the features its figures depend on (as run.json's cpu records them): figures are
# comparable only with ones measured on the same.
echo "# cpu: $(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1); features:$(
    for f in sse4_2 avx avx2 fma avx512f avx512bw avx512vl avx512_vnni avx512_bf16 avx512_fp16 \
        amx_tile amx_bf16 amx_int8; do
        grep -m1 '^flags' /proc/cpuinfo | tr ' ' '\n' | grep -qx "$f" && printf ' %s' "$f"
    done)"

record() { printf '%s\t%s\t%s\n' "$1" "$2" "$3" | tee -a "$log"; }

sim() { # build dir
    # sim-bench prints "<world> + <spec>: median N steps/s, ..." per case.
    "$2/sim-bench" --suite --steps 200000 --repeats 3 2>/dev/null |
        sed -n 's/^\(.*\): median \([0-9]*\) steps\/s.*/\1 \2/p' | sed 's/ + /+/' > "$work/sim.txt" || true
    while read -r name rate; do
        record "$1" "sim:$name" "$rate"
    done < "$work/sim.txt"
}

learner() { # build dir
    # learner-bench prints "threads 1 | <case label> | N updates/s | ...".
    "$2/learner-bench" --repeats 1 --updates 300 --a2c-updates 300 --threads 1 \
        --cases bare,dqn,dqn-ingest,dqn-publish,a2c,a2c-ln 2>/dev/null |
        awk -F'|' '/updates\/s/ {gsub(/^ +| +$/, "", $2); gsub(/ +/, "_", $2); split($3, u, " "); print $2, u[1]}' \
        > "$work/lb.txt" || true
    while read -r name rate; do
        record "$1" "learner:$name" "$rate"
    done < "$work/lb.txt"
}

fleet() { # build dir
    local r
    r=$("$2/launcher" bench --actors 2 --seconds 15 --runs-root "$work/runs" 2>/dev/null |
        sed -n 's/^BENCH .*env_steps_per_s=\([0-9]*\).*/\1/p')
    record "$1" "fleet:bench-2-actors" "${r:-nan}"
    # One actor: its own core, so the forward pass and the simulation alone set the rate.
    r=$("$2/launcher" bench --actors 1 --seconds 12 --runs-root "$work/runs" 2>/dev/null |
        sed -n 's/^BENCH .*env_steps_per_s=\([0-9]*\).*/\1/p')
    record "$1" "fleet:bench-1-actor" "${r:-nan}"
}

forward() { # build dir (builds from before forward-bench existed have none: skipped)
    [[ -x "$2/forward-bench" ]] || return 0
    # forward-bench prints "<batch> <implementation> <us/sample> ..."; the detected packed
    # kernel's row at batch 32 (the actors' default) is the build's figure.
    local us
    us=$("$2/forward-bench" --repeats 3 --batches 32 2>/dev/null |
        awk '$1 == 32 && $2 == "packed" { print $4; exit }')
    record "$1" "forward:us_per_sample_b32" "${us:-nan}"
}

solve() { # build dir
    local t0 t1 dir
    t0=$(date +%s.%N)
    dir=$("$2/launcher" --actors 2 --set run.max_seconds=120 --runs-root "$work/runs" 2>/dev/null |
        sed -n 's/^TRAIN run_dir=\([^ ]*\) .*/\1/p')
    t1=$(date +%s.%N)
    local reason=""
    [[ -n "$dir" && -f "$dir/summary.json" ]] &&
        reason=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1])).get("reason","?"))' "$dir/summary.json")
    record "$1" "solve:wall_s" "$(echo "$t1 - $t0" | bc)"
    echo "#   $1 stop reason: $reason"
}

for i in $(seq "$rounds"); do
    echo "# round $i"
    # Which build goes first alternates by round. With the old build always first, two builds
    # whose simulation code is the same differed by 3-5% on it; alternating, by 0-3% either way.
    order="old new"; (( i % 2 == 0 )) && order="new old"
    for b in $order; do
        dir=$old; [[ $b == new ]] && dir=$new
        sim "$b" "$dir"
        learner "$b" "$dir"
        fleet "$b" "$dir"
        forward "$b" "$dir"
        solve "$b" "$dir"
    done
done

echo "# medians (build, measurement, median, values)"
python3 - "$log" <<'EOF'
import collections, statistics, sys
vals = collections.defaultdict(list)
for line in open(sys.argv[1]):
    b, k, v = line.rstrip("\n").split("\t")
    try:
        vals[(k, b)].append(float(v))
    except ValueError:
        pass
for k in sorted({k for k, _ in vals}):
    o, n = vals.get((k, "old"), []), vals.get((k, "new"), [])
    mo = statistics.median(o) if o else float("nan")
    mn = statistics.median(n) if n else float("nan")
    print(f"{k:32s} old {mo:12.1f}  new {mn:12.1f}  new/old {mn / mo if mo else float('nan'):6.3f}  old={o} new={n}")
EOF
