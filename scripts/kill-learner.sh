#!/usr/bin/env bash
#! Does a resumed learner go on learning? For each seed: trains `launcher --actors 2 ARGS...`
#! with its target off for MAX_SECONDS, SIGKILLs the learner KILL_AT seconds in (the launcher
#! resumes it from the run's newest checkpoint), then prints the learner's metrics windows
#! before and after the resume (updates, env steps, loss, mean Q, rollbacks, skipped updates,
#! learning flags), the checkpoint it resumed from and the evaluations after the resume
#! (docs/benchmarks.md, "Learning that holds"). Keeps every run in a temp dir.
#!
#! Usage: scripts/kill-learner.sh SEEDS KILL_AT MAX_SECONDS [LAUNCHER ARGS...]
#!   scripts/kill-learner.sh 5 25 50   (KILL_AT well past the 5 s metrics interval: see runlog.py)
#! Needs the release build (LAUNCHER=PATH picks another launcher; it runs the binaries beside it).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
usage="usage: scripts/kill-learner.sh SEEDS KILL_AT MAX_SECONDS [LAUNCHER ARGS...]"
seeds="${1:?$usage}"; kill_at="${2:?$usage}"; max_s="${3:?$usage}"
shift 3
bin="${LAUNCHER:-target/release/launcher}"
[[ -x "$bin" ]] || { echo "kill-learner.sh: $bin missing; build with cargo build --release --workspace --bins" >&2; exit 1; }
out="$(mktemp -d /tmp/navfleet-kill.XXXXXX)"
echo "# learner killed at ${kill_at} s of ${max_s} s, $(date -u +%FT%TZ), $(nproc) cores, args: ${*:-(default)}, files in $out"
for seed in $(seq 1 "$seeds"); do
    d="$out/s$seed"
    "$bin" --actors 2 --run-dir "$d" "$@" --set run.seed="$seed" --set run.target_success=0 \
        --set run.max_seconds="$max_s" >"$d.log" 2>&1 &
    launcher=$!
    sleep "$kill_at"
    for p in /proc/[0-9]*; do
        exe=$(tr '\0' '\n' 2>/dev/null <"$p/cmdline" | head -n 1) || continue
        [[ "$exe" == */learner ]] && grep -qaF -- "$d" 2>/dev/null <"$p/cmdline" && kill -9 "${p#/proc/}"
    done
    wait "$launcher" || true
    python3 - "$d" "$seed" <<'PY'
import sys
sys.path.insert(0, "scripts")
from runlog import by_incarnation
d, seed = sys.argv[1], sys.argv[2]
inc = by_incarnation(f"{d}/metrics.jsonl")
evals = [[e["success_rate"] for e in es] for es in by_incarnation(f"{d}/evals.jsonl")]
resumed = [l.strip() for l in open(f"{d}/logs/learner.err") if "resuming from" in l]
print(f"\n## seed {seed}: {len(inc)} learner incarnations; {resumed[-1] if resumed else 'no resume'}\n")
print("| incarnation | t (s) | updates | env steps | loss | mean Q | rollbacks | skipped | flags |")
print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
f = lambda v: "-" if v is None else f"{v:.2f}"
for i, ms in enumerate(inc):
    for m in ms:
        print(f"| {i + 1} | {m['time_s']:.1f} | {m['updates']} | {m['env_steps']} | {f(m.get('loss'))} | "
              f"{f(m.get('mean_q'))} | {m.get('rollbacks', 0)} | {m.get('skipped_updates', 0)} | {m.get('learning_flags', 0)} |")
if len(evals) > 1:
    ev = evals[-1]
    print(f"\nevaluations after the resume: {len(ev)}, min {min(ev):.2f}, median {sorted(ev)[len(ev) // 2]:.2f}, "
          f"{sum(e < 0.9 for e in ev)} below 0.9")
PY
done
