#!/usr/bin/env bash
#! Measures how navfleet scales with actors on whatever machine it runs (the model it
#! checks is in docs/benchmarks.md, "Scaling beyond two cores"): the unit costs (one core's sim
#! steps/s, the standalone learner's updates/s), then for each actor count N the rollout fleet
#! alone (`launcher bench`, env steps/s) and the default training run (time to solve, updates/s,
#! env steps/s; median over seeds). Prints a markdown table; keeps every run's files in a temp dir.
#!
#! Usage: scripts/scale.sh [COUNTS="1 2 4 ... nproc"] [BENCH_SECONDS=15] [SEEDS=3] [MAX_SECONDS=120]
#! Needs the release binaries: cargo build --release --workspace --bins (LIBTORCH set as in
#! scripts/bootstrap-libtorch.sh).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cores="$(nproc)"
default_counts="1"
n=2
while (( n < cores )); do default_counts+=" $n"; n=$(( n * 2 )); done
(( cores > 1 )) && default_counts+=" $cores"
counts="${1:-$default_counts}"
secs="${2:-15}"
seeds="${3:-3}"
max_s="${4:-120}"
out="$(mktemp -d /tmp/navfleet-scale.XXXXXX)"
bin=target/release
for b in launcher sim-bench learner-bench; do
    [[ -x "$bin/$b" ]] || { echo "scale.sh: $bin/$b missing; build with cargo build --release --workspace --bins" >&2; exit 1; }
done
cpu="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')"
echo "# navfleet scaling, $(date -u +%FT%TZ), $cores cores ($cpu), files in $out"

# A failing tool leaves "-" in its cell rather than aborting the whole measurement.
sim=$("$bin/sim-bench" --steps 200000 --repeats 3 2>/dev/null | sed -n 's/.*median \([0-9]*\) steps\/s.*/\1/p' || true)
ups=$("$bin/learner-bench" --repeats 3 --updates 300 --threads 1 --cases dqn --obs-dim 4 --batch 128 2>/dev/null \
    | sed -n 's/.*Learner DQN standalone.*| *\([0-9.]*\) updates\/s.*/\1/p' || true)
echo "unit costs: sim ${sim:--} env steps/s on one core (static room, A1); learner ${ups:--} updates/s standalone (batch 128, 1 torch thread)"
echo
echo "| actors | bench env steps/s | train: time to solve (median, s) | train: updates/s | train: env steps/s |"
echo "|---:|---:|---:|---:|---:|"
fmt0() { awk -v v="$1" 'BEGIN { if (v + 0 == v) printf "%.0f", v; else print v }'; }
median() { sort -g | awk '{a[NR]=$1} END {if (NR == 0) print "-"; else print a[int((NR+1)/2)]}'; }
for n in $counts; do
    bench=$("$bin/launcher" bench --actors "$n" --seconds "$secs" --runs-root "$out/bench" 2>/dev/null \
        | sed -n 's/^BENCH .*env_steps_per_s=\([0-9]*\).*/\1/p' || true)
    : >"$out/train-$n.txt"
    for seed in $(seq 1 "$seeds"); do
        d="$out/train-$n-s$seed"
        "$bin/launcher" --actors "$n" --run-dir "$d" --set run.seed="$seed" \
            --set run.max_seconds="$max_s" >"$d.log" 2>&1 || true
        python3 - "$d" >>"$out/train-$n.txt" <<'EOF'
import json, re, sys
d = sys.argv[1]
try:
    s = json.load(open(f"{d}/summary.json"))
except OSError:
    sys.exit(0)
# Time to solve = launch to the stop line ("target reached: ... after T s"); summary.json's
# elapsed_s also counts the orderly shutdown (actors flushing, the final checkpoint), ~3 s.
m = re.search(r"after ([0-9.]+) s", s["reason"])
solved = s["reason"].startswith("target reached") and m
print(m.group(1) if solved else "inf", s["updates_per_s_mean"], s["env_steps_per_s_mean"])
EOF
    done
    t=$(cut -d' ' -f1 "$out/train-$n.txt" | median | awk '{ if ($1 + 0 == $1) printf "%.1f", $1; else print $1 }')
    u=$(cut -d' ' -f2 "$out/train-$n.txt" | median)
    e=$(cut -d' ' -f3 "$out/train-$n.txt" | median)
    printf '| %s | %s | %s | %s | %s |\n' "$n" "${bench:--}" "$t" "$(fmt0 "$u")" "$(fmt0 "$e")"
done
