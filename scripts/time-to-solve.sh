#!/usr/bin/env bash
#! Time to solve over seeds (docs/benchmarks.md "Time to solve"): runs
#! `launcher --actors 2 ARGS... --set run.seed=K` for K = 1..SEEDS, each capped at MAX_SECONDS,
#! and prints one markdown row per seed (time to the stop line, env steps, updates/s, the best
#! evaluation, the last training episode length, the evaluation's CPU cost per greedy step and
#! the update thread's core share) and the median. Keeps every run's files in a temp dir.
#!
#! With HOLD_S=30, each solved run is then resumed with its target off for 30 s more
#! (`launcher train --resume --set run.target_success=0 --set run.max_seconds=30`) and the row
#! adds the spread of the evaluations of that further training (min / median / max, and how
#! many fell below 0.9): does a converged policy stay converged?
#!
#! Usage: scripts/time-to-solve.sh SEEDS MAX_SECONDS [LAUNCHER ARGS...]
#!   scripts/time-to-solve.sh 5 60
#!   scripts/time-to-solve.sh 5 60 --env configs/worlds/dynamic_room.toml --env configs/lidar/A3.toml
#! Needs the release launcher: cargo build --release --workspace --bins (LAUNCHER=PATH picks another
#! build; it runs the learner and actor binaries beside it).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
seeds="${1:?usage: scripts/time-to-solve.sh SEEDS MAX_SECONDS [LAUNCHER ARGS...]}"
max_s="${2:?usage: scripts/time-to-solve.sh SEEDS MAX_SECONDS [LAUNCHER ARGS...]}"
shift 2
bin="${LAUNCHER:-target/release/launcher}"
[[ -x "$bin" ]] || { echo "time-to-solve.sh: $bin missing; build with cargo build --release --workspace --bins" >&2; exit 1; }
out="$(mktemp -d /tmp/navfleet-tts.XXXXXX)"
echo "# time to solve, $(date -u +%FT%TZ), $(nproc) cores, args: ${*:-(default)}, files in $out"
echo
hold="${HOLD_S:-0}"
if [[ "$hold" != 0 ]]; then
    echo "| seed | stop line | env steps | updates/s | best eval | last ep_len | eval us/step | cpu_main | evals in the next ${hold} s: min / median / max (below 0.9) |"
    echo "|---:|---:|---:|---:|---:|---:|---:|---:|---|"
else
    echo "| seed | stop line | env steps | updates/s | best eval | last ep_len | eval us/step | cpu_main |"
    echo "|---:|---:|---:|---:|---:|---:|---:|---:|"
fi
: >"$out/times.txt"
for seed in $(seq 1 "$seeds"); do
    d="$out/s$seed"
    "$bin" --actors 2 --run-dir "$d" "$@" --set run.seed="$seed" --set run.max_seconds="$max_s" \
        >"$d.log" 2>&1 || true
    held=""
    if [[ "$hold" != 0 ]] && grep -q '"reason": "target reached' "$d/summary.json" 2>/dev/null; then
        # A copy is resumed, so the row's other columns still describe the run that solved.
        cp -r "$d" "$d.hold"
        n_before=$(wc -l <"$d/evals.jsonl")
        "$bin" train --resume --run-dir "$d.hold" --set run.target_success=0 --set run.max_seconds="$hold" \
            >"$d.hold.log" 2>&1 || true
        held=$(python3 -c '
import json, statistics, sys
ev = [json.loads(l)["success_rate"] for l in open(sys.argv[1]).readlines()[int(sys.argv[2]):] if l.strip()]
print(f"{min(ev):.2f} / {statistics.median(ev):.2f} / {max(ev):.2f} ({sum(e < 0.9 for e in ev)} of {len(ev)})" if ev else "no evaluation")
' "$d.hold/evals.jsonl" "$n_before")
    fi
    python3 - "$d" "$seed" "$out/times.txt" "$held" <<'EOF'
import json, re, statistics, sys
d, seed, times, held = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
def lines(name):
    try:
        return [json.loads(l) for l in open(f"{d}/{name}") if l.strip()]
    except OSError:
        return []
try:
    s = json.load(open(f"{d}/summary.json"))
except OSError:
    print(f"| {seed} | no summary.json (see {d}.log) | | | | | | |" + (" |" if held else ""))
    sys.exit(0)
# The stop line: "target reached: ... after T s" (summary.json's elapsed_s adds the ~3 s shutdown).
m = re.search(r"after ([0-9.]+) s", s["reason"])
t = float(m.group(1)) if s["reason"].startswith("target reached") and m else float("inf")
open(times, "a").write(f"{t}\n")
evals = lines("evals.jsonl")
best = max((e["success_rate"] for e in evals), default=float("nan"))
per_step = [e["cpu_s"] / e["steps"] * 1e6 for e in evals if e.get("steps")]
metrics = [m for m in lines("metrics.jsonl") if "cpu_main" in m]
ep_len = (s.get("last_counters") or {}).get("ep_len")
ep_len = float("nan") if ep_len is None else ep_len
env_steps = max((r.get("actor_env_steps", 0) for r in lines("throughput.jsonl")), default=0)
cpu_main = statistics.median([m["cpu_main"] for m in metrics]) if metrics else float("nan")
us = statistics.median(per_step) if per_step else float("nan")
stop = f"{t:.1f} s" if t != float("inf") else f"not within the cap"
print(f"| {seed} | {stop} | {env_steps} | {s.get('updates_per_s_mean', 0):.0f} | "
      f"{best:.2f} | {ep_len:.0f} | {us:.1f} | {cpu_main:.2f} |" + (f" {held} |" if held else ""))
EOF
done
sort -g "$out/times.txt" | awk '{a[NR]=$1} END { if (NR) printf "\nmedian time to the stop line: %s s over %d seeds (inf = not within the cap)\n", a[int((NR+1)/2)], NR }'
