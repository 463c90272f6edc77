#!/usr/bin/env bash
#! The point-pairs paper's experiment (§2-3, Fig. 2b): Local Notion A2C on Cartesian LiDAR point
#! pairs in randomly generated worlds (configs/worlds/random_000.toml +
#! configs/experiments/pointpairs_a2c.toml), as one `launcher sweep` over these runs (a grid of
#! named bundles) x SEEDS seeds, each evaluated with `launcher eval` and plotted with `launcher plot`:
#!   paper-loop    the paper's own loop: 1 actor, 1 world, an update after every step, 1000 episodes;
#!   fleet         2 actors x 32 worlds, segments of 5 steps, 16 per update, FLEET_SECONDS long;
#!   fleet-sparse  as fleet, with the paper's distance term K set to 0 (a stated deviation, see
#!                 docs/results/pointpairs-a2c.md);
#!   fleet-code-advantage  as fleet, with the terminal-step advantage of the paper's published code;
#!   paper-loop-strict  paper-loop under strict on-policy lock-step (learner.a2c.lock_step: the
#!                 actor waits for every update's weights; policy lag 0);
#!   paper-loop-author-strict  paper-loop-strict in the author's own simulator world
#!                 (configs/worlds/pointpairs_author.toml: 15 obstacles, 90 rays, 0.4 m robot,
#!                 300-step terminal limit).
#! (The default set is the first four; name the others as arguments.)
#! Each run writes OUT_DIR/RUN/ (figures, result.json, summary.json, config.toml, and curves.json:
#! the periodic greedy evaluations, the policy entropy at most once a second, the policy lag's
#! windows, training returns and lengths per second and per 100 of the first 1000 episodes; further
#! seeds OUT_DIR/RUN-seed<S>/); the table covers every run present; OUT_DIR/sweep.json and sweep.md
#! hold mean ± 95% interval over the seeds; OUT_DIR/provenance.json gets one session per call (UTC
#! start and end, command, machine, git revision, each run's training times), and a run redone
#! leaves the older session. scripts/pointpairs-report.py writes docs/results/pointpairs-a2c.md
#! from these files.
#! Usage: scripts/pointpairs-a2c.sh [OUT_DIR=docs/results/pointpairs-a2c] [RUN ...]
#! Env: FLEET_SECONDS (300), SEED (first seed, 1), SEEDS (1), PP_SWEEP_DIR (the cells' run
#!      directories, default runs/pointpairs-a2c-<OUT_DIR name>; rerun to resume),
#!      LAUNCHER (target/release/launcher).
set -euo pipefail
args=("$@")
started_utc="$(date -u +%Y-%m-%dT%H:%M:%SZ)"; started_s="$(date +%s)"
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:-docs/results/pointpairs-a2c}"; shift || true
all=(paper-loop fleet fleet-sparse fleet-code-advantage paper-loop-strict paper-loop-author-strict)
default=(paper-loop fleet fleet-sparse fleet-code-advantage)
names=("$@"); [[ ${#names[@]} -eq 0 ]] && names=("${default[@]}")
fleet_s="${FLEET_SECONDS:-300}"; seed="${SEED:-1}"; seeds="${SEEDS:-1}"
sweep_dir="${PP_SWEEP_DIR:-runs/pointpairs-a2c-$(basename "$out")}"
L="${LAUNCHER:-target/release/launcher}"
[[ -x "$L" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
mkdir -p "$out"
fleet="run.max_episodes=0;run.max_seconds=$fleet_s"
loop="actors=1;actor.num_envs=1;actor.batch_len=1;learner.a2c.n_steps=1;learner.a2c.batch_segments=1;learner.a2c.max_ready_batches=64"
strict="learner.a2c.lock_step=true;learner.publish_every_updates=1"
variants=()
for name in "${names[@]}"; do
    case "$name" in
        paper-loop) variants+=("paper-loop{$loop}") ;;
        paper-loop-strict) variants+=("paper-loop-strict{$loop;$strict}") ;;
        paper-loop-author-strict) variants+=("paper-loop-author-strict{$loop;$strict;env=configs/worlds/pointpairs_author.toml}") ;;
        fleet) variants+=("fleet{$fleet}") ;;
        fleet-sparse) variants+=("fleet-sparse{$fleet;env.reward.distance_gain=0.0}") ;;
        fleet-code-advantage) variants+=("fleet-code-advantage{$fleet;learner.a2c.terminal_advantage=reward}") ;;
        *) echo "unknown run $name (${all[*]})" >&2; exit 2 ;;
    esac
done
rc=0
done_runs=()  # pairs: destination name, cell directory (for provenance.json)
"$L" sweep --out "$sweep_dir" --actors 2 --seeds "$seeds" --seed-base "$seed" \
    --env configs/worlds/random_000.toml --config configs/experiments/pointpairs_a2c.toml \
    --grid "run=$(IFS=,; echo "${variants[*]}")" \
    --eval-world train --eval-max-attempts 2000 || rc=$?
# 1: some cells failed (listed in sweep.json); the others are still reported. 2: bad arguments.
[[ $rc -eq 0 || $rc -eq 1 ]] || exit "$rc"
cp "$sweep_dir/sweep.json" "$sweep_dir/sweep.md" "$out/"
for name in "${names[@]}"; do
    for ((i = 0; i < seeds; i++)); do
        s=$((seed + i)); run="$sweep_dir/cells/run=${name}__seed=$s"
        dest="$out/$name"; [[ $i -gt 0 ]] && dest="$out/$name-seed$s"
        [[ -f "$run/eval/eval-train.json" ]] || { echo "$name seed $s did not finish, see $run" >&2; continue; }
        "$L" plot "$run" --out "$dest" > /dev/null 2>&1
        cp "$run/summary.json" "$run/config.toml" "$dest/"
        python3 - "$name" "$s" "$run" > "$dest/result.json" <<'PY'
import json, sys
name, seed, run = sys.argv[1:4]
ev = json.load(open(f"{run}/eval/eval-train.json"))
summary = json.load(open(f"{run}/summary.json"))
blocks = [json.loads(l) for l in open(f"{run}/episodes.jsonl")]
def mean_return(lo, hi):
    sel = [b for b in blocks if lo <= b["episode"] <= hi]
    n = sum(b["count"] for b in sel)
    return sum(b["return_mean"] * b["count"] for b in sel) / n if n else None
total = blocks[-1]["episode"] + blocks[-1]["count"] - 1
m = [json.loads(l) for l in open(f"{run}/metrics.jsonl")]
t1000 = next((b["time_s"] for b in blocks if b["episode"] + b["count"] - 1 >= 1000), None)
print(json.dumps({
    "run": name, "seed": int(seed), "train_wall_s": summary["elapsed_s"], "episodes": total,
    "env_steps": m[-1]["env_steps"], "updates": m[-1]["updates"],
    "learner_s_to_episode_1000": t1000,
    "return_first_100": mean_return(1, 100), "return_901_1000": mean_return(901, 1000),
    "return_last_1000": mean_return(max(1, total - 999), total),
    "entropy_final": m[-1]["entropy"], "policy_lag_mean_final": m[-1]["policy_lag_mean"],
    "policy_lag_max": max((x["policy_lag_max"] for x in m if x.get("policy_lag_max") is not None), default=None),
    "segments_dropped": m[-1]["segments_dropped"],
    "eval_success_rate": ev["success_rate"], "eval_targets": ev["targets_reached"],
    "eval_attempts": ev["attempts"], "eval_collisions": ev["collisions"],
    "eval_timeouts": ev["timeouts"], "eval_steps_per_target": ev["steps_per_target"],
    "eval_total_score": ev["total_score"],
}))
PY
        python3 - "$run" > "$dest/curves.json" <<'PY'
# The curves the report's prose needs, small enough to commit: periodic greedy evaluations, the
# entropy (at most one point per second), the policy lag's windows, returns and lengths per second
# of learner time and per 100 of the first 1000 episodes.
import json, os, sys
run = sys.argv[1]
def rows(name):
    out = []
    if os.path.exists(f"{run}/{name}"):
        for l in open(f"{run}/{name}"):
            try:
                out.append(json.loads(l))
            except ValueError:  # a torn last line of a killed writer
                pass
    return out
g = lambda v: None if v is None else float(f"{v:.5g}")
cols = lambda rs, keys: {k: [g(r.get(k)) for r in rs] for k in keys}
ev, m, ep = rows("evals.jsonl"), rows("metrics.jsonl"), rows("episodes.jsonl")
ent, last = [], None
for x in m:
    if x.get("entropy") is not None and (last is None or x["time_s"] >= last + 1.0):
        ent.append(x); last = x["time_s"]
lag = [x["policy_lag_max"] for x in m if x.get("policy_lag_max") is not None]
per_s = {}
for b in ep:
    s = per_s.setdefault(int(b["time_s"]), {"time_s": int(b["time_s"]), "count": 0, "r": 0.0, "l": 0.0})
    s["count"] += b["count"]; s["r"] += b["return_mean"] * b["count"]; s["l"] += b["len_mean"] * b["count"]
    s["episodes"] = b["episode"] + b["count"] - 1; s["env_steps"] = b["received"]
per_s = [dict(s, return_mean=s["r"] / s["count"], len_mean=s["l"] / s["count"]) for _, s in sorted(per_s.items())]
first = []
for lo in range(1, 1001, 100):
    sel = [b for b in ep if lo <= b["episode"] and b["episode"] + b["count"] - 1 < lo + 100]
    n = sum(b["count"] for b in sel)
    if n:
        first.append({"episode": lo, "count": n,
                      "return_mean": sum(b["return_mean"] * b["count"] for b in sel) / n,
                      "len_mean": sum(b["len_mean"] * b["count"] for b in sel) / n})
curves = {
    "format": "navfleet-pointpairs-curves/1",
    "evals": cols(ev, ["time_s", "env_steps", "success_rate", "targets_reached", "attempts",
                       "collisions", "timeouts", "steps_per_target"]),
    "entropy": cols(ent, ["time_s", "env_steps", "entropy"]),
    "policy_lag": {"windows": len(lag), "windows_lagging": sum(1 for v in lag if v > 0),
                   "max": max(lag, default=None)},
    "returns_per_s": cols(per_s, ["time_s", "count", "episodes", "env_steps", "return_mean",
                                  "len_mean"]),
    "first_1000_per_100": cols(first, ["episode", "count", "return_mean", "len_mean"]),
}
print("{\n" + ",\n".join(f'"{k}": {json.dumps(v, separators=(",", ":"))}' for k, v in curves.items()) + "\n}")
PY
        done_runs+=("$(basename "$dest")" "$run")
        echo "$name seed $s: $(cat "$dest/result.json")"
    done
done
python3 - "$out" "${all[@]}" <<'PY'
import glob, json, os, sys
out, names = sys.argv[1], sys.argv[2:]
rows = []
for n in names:
    for d in [f"{out}/{n}"] + sorted(glob.glob(f"{out}/{n}-seed*")):
        if os.path.exists(f"{d}/result.json"):
            rows.append(json.load(open(f"{d}/result.json")))
f = lambda v, p="%.1f": "-" if v is None else p % v
with open(f"{out}/table.md", "w") as t:
    t.write("| run | seed | wall-clock | episodes | env steps | updates | return, episodes 1-100 | return, 901-1000 | return, last 1000 | final entropy | policy lag, mean of the last window / max | segments dropped | eval success | eval collisions / time-outs | steps per target |\n")
    t.write("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    for r in rows:
        t.write(f"| {r['run']} | {r.get('seed', '-')} | {r['train_wall_s']:.0f} s | {r['episodes']} | {r['env_steps']} | {r['updates']} | "
                f"{f(r['return_first_100'])} | {f(r['return_901_1000'])} | {f(r['return_last_1000'])} | "
                f"{r['entropy_final']:.3f} | {f(r.get('policy_lag_mean_final'))} / {f(r.get('policy_lag_max'), '%.0f')} | {f(r.get('segments_dropped'), '%.0f')} | "
                f"{100*r['eval_success_rate']:.1f}% ({r['eval_targets']}/{r['eval_attempts']}) | "
                f"{r['eval_collisions']} / {r['eval_timeouts']} | {r['eval_steps_per_target']:.1f} |\n")
PY
# provenance.json: this call as one session (runs redone here leave the older sessions).
cmd="$(for v in FLEET_SECONDS SEED SEEDS PP_SWEEP_DIR LAUNCHER; do
    if [[ -n "${!v:-}" ]]; then printf '%s=%q ' "$v" "${!v}"; fi
done; printf 'scripts/pointpairs-a2c.sh'; if [[ ${#args[@]} -gt 0 ]]; then printf ' %q' "${args[@]}"; fi)"
gpu="$(nvidia-smi -L 2>/dev/null | head -n 1 || true)"
python3 - "$out" "$started_utc" "$(date -u +%Y-%m-%dT%H:%M:%SZ)" "$(($(date +%s) - started_s))" \
    "$cmd" "$gpu" "$sweep_dir" "$(nproc)" ${done_runs[@]+"${done_runs[@]}"} <<'PY'
import datetime, json, os, platform, subprocess, sys
out, started, ended, wall_s, cmd, gpu, sweep_dir, nproc, *pairs = sys.argv[1:]
runs = dict(zip(pairs[0::2], pairs[1::2]))
path = f"{out}/provenance.json"
prov = json.load(open(path)) if os.path.exists(path) else {}
prov["about"] = ("When, where and how the runs in this directory were made, one session per call of "
                 "scripts/pointpairs-a2c.sh; read by scripts/pointpairs-report.py.")
utc = lambda t: datetime.datetime.fromtimestamp(t, datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
trained = {}
for name, run in runs.items():
    try:
        t0 = json.load(open(f"{run}/run.json"))["started_unix_s"]
        t1 = t0 + json.load(open(f"{run}/summary.json"))["elapsed_s"]
        trained[name] = {"started_utc": utc(t0), "ended_utc": utc(t1)}
    except (OSError, KeyError, ValueError):
        pass
def git(*a):
    try:
        return subprocess.run(["git", *a], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
cpuinfo = open("/proc/cpuinfo").read().splitlines() if os.path.exists("/proc/cpuinfo") else []
model = next((l.split(":", 1)[1].strip() for l in cpuinfo if l.startswith("model name")), "unknown")
virtual = any(l.startswith("flags") and " hypervisor" in l for l in cpuinfo)
mem_kb = next((int(l.split()[1]) for l in open("/proc/meminfo") if l.startswith("MemTotal")), 0)
sessions = []
for s in prov.get("sessions", []):
    s["runs"] = [r for r in s["runs"] if r not in runs]
    if s["runs"]:
        sessions.append(s)
if runs:
    sessions.append({
        "command": cmd, "runs": list(runs), "started_utc": started, "ended_utc": ended,
        "wall_s": int(wall_s), "trained": trained, "sweep_dir": sweep_dir,
        "git_revision": git("rev-parse", "HEAD"), "git_dirty": bool(git("status", "--porcelain")),
        "machine": {"arch": platform.machine(), "cpus": int(nproc),
                    "cpu_kind": "vCPU" if virtual else "cores", "cpu_model": model,
                    "memory_gib": round(mem_kb / 2**20), "gpu": gpu or "no GPU"},
    })
prov["sessions"] = sessions
with open(path + ".tmp", "w") as f:
    f.write(json.dumps(prov, indent=2) + "\n")
os.replace(path + ".tmp", path)
PY
echo "results: $out/table.md (cells: $sweep_dir)"
exit "$rc"
