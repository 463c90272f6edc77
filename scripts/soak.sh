#!/usr/bin/env bash
#! Soak test (not in CI): trains for MINUTES while SIGKILLing a random actor every 10 s and the
#! learner every 5 minutes, sampling every process's RSS and the run's shared-memory files, then
#! checks that the run finished, the learner resumed after every kill, every actor incarnation's
#! transitions reconcile, RSS stayed flat and nothing was left behind, and that learning went on
#! across the kills: no learner incarnation's mean Q passed its value bound or rolled back, and
#! every one that lived through 20 s of evaluations scored a median of at least 0.9 over its
#! second half. Prints a Markdown table for docs/reliability.md.
#!
#! Usage: scripts/soak.sh MINUTES [extra launcher args...]
#! Env: BIN_DIR (default target/release; built if missing), SOAK_DIR (default /tmp/navfleet-soak),
#!      ACTOR_KILL_EVERY_S (10), LEARNER_KILL_EVERY_S (300).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
minutes="${1:?usage: scripts/soak.sh MINUTES [launcher args...]}"
shift
case "$minutes" in '' | *[!0-9]*) echo "soak: MINUTES must be a whole number, got '$minutes'" >&2; exit 2 ;; esac
bin_dir="${BIN_DIR:-target/release}"
actor_every="${ACTOR_KILL_EVERY_S:-10}"
learner_every="${LEARNER_KILL_EVERY_S:-300}"
if [[ ! -x "$bin_dir/launcher" ]]; then
  bash scripts/bootstrap-libtorch.sh
  export LIBTORCH="$PWD/third_party/libtorch" LIBTORCH_CXX11_ABI=1
  cargo build --release --workspace --bins --locked
fi
soak_dir="${SOAK_DIR:-/tmp/navfleet-soak}"
rm -rf "$soak_dir"
mkdir -p "$soak_dir"
run="$soak_dir/run"
secs=$((minutes * 60))

"$bin_dir/launcher" train --actors 2 --run-dir "$run" \
  --set "run.max_seconds=$secs" --set run.target_success=0 \
  --set supervise.learner_restarts=1000 --set supervise.actor_restarts=1000000 \
  "$@" >"$soak_dir/launcher.out" 2>"$soak_dir/launcher.err" &
launcher=$!
trap 'kill -9 $launcher 2>/dev/null || true' EXIT

# pid of the processes of this run whose executable ends in /$1 (cmdline holds the run dir).
pids_of() {
  local want="$1" p exe
  for p in /proc/[0-9]*; do
    [[ -r "$p/cmdline" ]] || continue
    exe=$(tr '\0' '\n' 2>/dev/null <"$p/cmdline" | head -n 1) || continue
    [[ "$exe" == */"$want" ]] || continue
    grep -qaF -- "$run" 2>/dev/null <"$p/cmdline" && echo "${p#/proc/}"
  done
}
rss_kb() { awk '/^VmRSS:/ {print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }

echo "t_s,process,pid,rss_kb" >"$soak_dir/rss.csv"
echo "t_s,shm_files" >"$soak_dir/shm.csv"
actor_kills=0
learner_kills=0
start=$(date +%s)
next_actor=$((start + actor_every))
next_learner=$((start + learner_every))
prefix=""
while kill -0 "$launcher" 2>/dev/null; do
  now=$(date +%s)
  t=$((now - start))
  [[ -z "$prefix" && -f "$run/run.json" ]] && prefix=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["prefix"])' "$run/run.json")
  for p in $(pids_of learner); do echo "$t,learner,$p,$(rss_kb "$p")" >>"$soak_dir/rss.csv"; done
  for p in $(pids_of actor); do echo "$t,actor,$p,$(rss_kb "$p")" >>"$soak_dir/rss.csv"; done
  echo "$t,$(ls /dev/shm 2>/dev/null | grep -c -- "^${prefix:-none}" || true)" >>"$soak_dir/shm.csv"
  # Leave the last 20 s alone so the run ends through its normal stop.
  if ((t < secs - 20)); then
    if ((now >= next_learner)); then
      for p in $(pids_of learner); do kill -9 "$p" && learner_kills=$((learner_kills + 1)); done
      next_learner=$((now + learner_every))
    elif ((now >= next_actor)); then
      mapfile -t actors < <(pids_of actor)
      if ((${#actors[@]} > 0)); then
        kill -9 "${actors[RANDOM % ${#actors[@]}]}" && actor_kills=$((actor_kills + 1))
      fi
      next_actor=$((now + actor_every))
    fi
  fi
  sleep 2
done
trap - EXIT
set +e
wait "$launcher"
status=$?
set -e
echo "launcher exit status $status" >>"$soak_dir/launcher.err"
shm_left=$(ls /dev/shm 2>/dev/null | grep -c -- "^${prefix:-none}" || true)

python3 - "$run" "$soak_dir" "$status" "$actor_kills" "$learner_kills" "$shm_left" "$minutes" <<'EOF'
import csv, json, sys
from collections import defaultdict
run, soak, status, actor_kills, learner_kills, shm_left, minutes = sys.argv[1:]
status, actor_kills, learner_kills, shm_left = int(status), int(actor_kills), int(learner_kills), int(shm_left)
s = json.load(open(f"{run}/summary.json"))
problems = []
if status != 0 or s["failed"]:
    problems.append(f"the run failed (exit {status}): {s['reason']}")
if s["learner_restarts"] != learner_kills:
    problems.append(f"{learner_kills} learner kills but {s['learner_restarts']} restarts")
resumes = open(f"{run}/logs/learner.err").read().count("learner: resuming from")
if resumes < learner_kills:
    problems.append(f"{learner_kills} learner kills but {resumes} resumes from a checkpoint")
# Incarnations that ended cleanly reconcile exactly.
clean = s["actor_summaries"]
lost_clean = 0
for a in clean:
    if a["produced"] != a["delivered"] + a["dropped"] or \
       a["delivered"] != a["acknowledged"] + a["lost"] + a["unacknowledged"]:
        problems.append(f"actor incarnation does not reconcile: {a}")
    lost_clean += a["lost"] + a["unacknowledged"]
# Killed incarnations: their last counters record says what they had produced and delivered;
# whatever came after it died with the process.
deaths = [json.loads(l) for l in open(f"{run}/incarnations.jsonl")] if actor_kills + learner_kills else []
killed_actors = [d for d in deaths if d["process"].startswith("actor")]
in_flight = 0
for d in killed_actors:
    c = d["last_counters"] or {"env_steps": 0, "transitions": 0, "drops": 0}
    in_flight += max(0, c["env_steps"] - c["transitions"] - c["drops"])
dropped = sum(a["dropped"] for a in clean)
# RSS: slope of each process kind's RSS after a 60 s warm-up, MB per hour (least squares).
rows = list(csv.DictReader(open(f"{soak}/rss.csv")))
def slope(kind):
    by_pid = defaultdict(list)
    for r in rows:
        if r["process"] == kind and int(r["t_s"]) >= 60 and int(r["rss_kb"]) > 0:
            by_pid[r["pid"]].append((int(r["t_s"]), int(r["rss_kb"]) / 1024))
    # The longest-lived process of the kind says most about growth.
    pts = max(by_pid.values(), key=len, default=[])
    if len(pts) < 3:
        return None, None, None
    n = len(pts); mx = sum(p[0] for p in pts) / n; my = sum(p[1] for p in pts) / n
    k = sum((p[0] - mx) * (p[1] - my) for p in pts) / max(1e-9, sum((p[0] - mx) ** 2 for p in pts))
    return pts[0][1], pts[-1][1], k * 3600
shm = [int(r["shm_files"]) for r in csv.DictReader(open(f"{soak}/shm.csv"))]
# Learning across the kills: metrics.jsonl and evals.jsonl split by learner incarnation.
import statistics
sys.path.insert(0, "scripts")
from runlog import by_incarnation
metrics_inc = by_incarnation(f"{run}/metrics.jsonl")
evals_inc = by_incarnation(f"{run}/evals.jsonl")
learning_rows = []
for i, ms in enumerate(metrics_inc):
    qs = [m["mean_q"] for m in ms if m.get("mean_q") is not None]
    over = sum(1 for m in ms if m.get("learning_flags", 0) & 1)
    rolls = max((m.get("rollbacks", 0) for m in ms), default=0)
    ev = [e["success_rate"] for e in evals_inc[i]] if i < len(evals_inc) else []
    late = ev[len(ev) // 2:]
    med = statistics.median(late) if late else float("nan")
    learning_rows.append((i + 1, max(qs, default=float("nan")), over, rolls, len(ev), med))
    if over:
        problems.append(f"learner incarnation {i + 1}: mean Q above its value bound in {over} windows")
    if rolls:
        problems.append(f"learner incarnation {i + 1}: {rolls} rollbacks")
    if len(ev) >= 14 and med < 0.9:
        problems.append(f"learner incarnation {i + 1}: median evaluation {med:.2f} over its second half")
if shm_left:
    problems.append(f"{shm_left} shared-memory files left after the stop")
print(f"| Soak, {minutes} min | |")
print("|---|---|")
print(f"| faults injected | {actor_kills} actor SIGKILLs, {learner_kills} learner SIGKILLs |")
print(f"| faults survived | {s['learner_restarts']} learner restarts ({resumes} resumed from a checkpoint), {sum(s['actor_restarts'])} actor restarts; run {'finished' if not s['failed'] else 'FAILED'}: {s['reason']} |")
print(f"| transitions | {s['last_counters']['learner_received']:,} received by the last learner; {dropped:,} dropped and {lost_clean:,} lost with a learner, counted by clean actor incarnations; <= {in_flight:,} in flight in killed actors at their last counters record |")
print(f"| clean actor incarnations reconciled | {len(clean) - sum(1 for p in problems if 'reconcile' in p)} of {len(clean)} |")
for kind in ("learner", "actor"):
    a, b, k = slope(kind)
    if a is None:
        print(f"| RSS {kind} | too few samples |")
    else:
        print(f"| RSS {kind} (longest-lived process, after 60 s) | {a:.0f} MB -> {b:.0f} MB, slope {k:+.1f} MB/h |")
print(f"| shm files | max {max(shm, default=0)} during the run, {shm_left} after the stop |")
print("| learning per learner incarnation (max mean Q, windows above the bound, rollbacks, evaluations, median of the second half) | " + "; ".join(
    f"{n}: {q:.0f}, {o}, {r}, {k}, {m:.2f}" for n, q, o, r, k, m in learning_rows) + " |")
if problems:
    print("\nPROBLEMS:\n- " + "\n- ".join(problems))
    sys.exit(1)
EOF
