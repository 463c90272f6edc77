#!/usr/bin/env bash
#! The point-pairs paper's experiment (§2-3, Fig. 2b): Local Notion A2C on Cartesian LiDAR point
#! pairs in randomly generated worlds (configs/worlds/random_000.toml +
#! configs/experiments/pointpairs_a2c.toml), in three runs, each evaluated with `launcher eval`
#! and plotted with `launcher plot`:
#!   paper-loop    the paper's own loop: 1 actor, 1 world, an update after every step, 1000 episodes;
#!   fleet         2 actors x 32 worlds, segments of 5 steps, 16 per update, FLEET_SECONDS long;
#!   fleet-sparse  as fleet, with the paper's distance term K set to 0 (a stated deviation, see
#!                 docs/results/pointpairs-a2c.md);
#!   fleet-code-advantage  as fleet, with the terminal-step advantage of the paper's published code.
#! Each run writes OUT_DIR/RUN/ (figures, result.json); the table covers every run present.
#! Usage: scripts/pointpairs-a2c.sh [OUT_DIR=docs/results/pointpairs-a2c] [RUN ...]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:-docs/results/pointpairs-a2c}"; shift || true
all=(paper-loop fleet fleet-sparse fleet-code-advantage)
names=("$@"); [[ ${#names[@]} -eq 0 ]] && names=("${all[@]}")
fleet_s="${FLEET_SECONDS:-300}"; seed="${SEED:-1}"
L=target/release/launcher
[[ -x "$L" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
mkdir -p "$out"
runs="$(mktemp -d /tmp/navfleet-pointpairs.XXXXXX)"
base=(--env configs/worlds/random_000.toml --config configs/experiments/pointpairs_a2c.toml
      --set run.seed="$seed")
for name in "${names[@]}"; do
    case "$name" in
        paper-loop) actors=1; extra=(--set actor.num_envs=1 --set actor.batch_len=1
                      --set learner.a2c.n_steps=1 --set learner.a2c.batch_segments=1
                      --set learner.a2c.max_ready_batches=64) ;;
        fleet) actors=2; extra=(--set run.max_episodes=0 --set run.max_seconds="$fleet_s") ;;
        fleet-sparse) actors=2; extra=(--set run.max_episodes=0 --set run.max_seconds="$fleet_s"
                        --set env.reward.distance_gain=0.0) ;;
        fleet-code-advantage) actors=2; extra=(--set run.max_episodes=0 --set run.max_seconds="$fleet_s"
                        --set learner.a2c.terminal_advantage=reward) ;;
        *) echo "unknown run $name (${all[*]})" >&2; exit 2 ;;
    esac
    run="$runs/$name"
    start=$(date +%s.%N)
    "$L" train --actors "$actors" "${base[@]}" "${extra[@]}" --set run.name="pp-$name" \
        --run-dir "$run" > "$run.log" 2>&1 || { echo "training $name failed, see $run.log" >&2; exit 1; }
    train_s=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$start" "$(date +%s.%N)")
    line=$("$L" eval --checkpoint "$run" --world train --max-attempts 2000 --no-trajectory \
        --out "$run/eval" 2>>"$run.log" | grep '^EVAL')
    "$L" plot "$run" --out "$out/$name" > /dev/null 2>&1
    cp "$run/summary.json" "$out/$name/summary.json"
    cp "$run/config.toml" "$out/$name/config.toml"
    python3 - "$name" "$train_s" "$run" "$line" > "$out/$name/result.json" <<'PY'
import json, sys
name, train_s, run, line = sys.argv[1:5]
kv = dict(p.split("=", 1) for p in line.split()[1:])
blocks = [json.loads(l) for l in open(f"{run}/episodes.jsonl")]
def mean_return(lo, hi):
    sel = [b for b in blocks if lo <= b["episode"] <= hi]
    n = sum(b["count"] for b in sel)
    return sum(b["return_mean"] * b["count"] for b in sel) / n if n else None
total = blocks[-1]["episode"] + blocks[-1]["count"] - 1
m = [json.loads(l) for l in open(f"{run}/metrics.jsonl")]
t1000 = next((b["time_s"] for b in blocks if b["episode"] + b["count"] - 1 >= 1000), None)
print(json.dumps({
    "run": name, "train_wall_s": float(train_s), "episodes": total,
    "env_steps": m[-1]["env_steps"], "updates": m[-1]["updates"],
    "learner_s_to_episode_1000": t1000,
    "return_first_100": mean_return(1, 100), "return_901_1000": mean_return(901, 1000),
    "return_last_1000": mean_return(max(1, total - 999), total),
    "entropy_final": m[-1]["entropy"], "policy_lag_mean_final": m[-1]["policy_lag_mean"],
    "segments_dropped": m[-1]["segments_dropped"],
    "eval_success_rate": float(kv["success_rate"]), "eval_targets": int(kv["reached"]),
    "eval_attempts": int(kv["attempts"]), "eval_collisions": int(kv["collisions"]),
    "eval_timeouts": int(kv["timeouts"]), "eval_steps_per_target": float(kv["steps_per_target"]),
    "eval_total_score": float(kv["total_score"]),
}))
PY
    echo "$name done in ${train_s} s: $(cat "$out/$name/result.json")"
done
python3 - "$out" "${all[@]}" <<'PY'
import json, os, sys
out, names = sys.argv[1], sys.argv[2:]
rows = [json.load(open(f"{out}/{n}/result.json")) for n in names if os.path.exists(f"{out}/{n}/result.json")]
f = lambda v, p="%.1f": "-" if v is None else p % v
with open(f"{out}/table.md", "w") as t:
    t.write("| run | wall-clock | episodes | env steps | updates | return, episodes 1-100 | return, 901-1000 | return, last 1000 | final entropy | eval success | eval collisions / time-outs | steps per target |\n")
    t.write("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    for r in rows:
        t.write(f"| {r['run']} | {r['train_wall_s']:.0f} s | {r['episodes']} | {r['env_steps']} | {r['updates']} | "
                f"{f(r['return_first_100'])} | {f(r['return_901_1000'])} | {f(r['return_last_1000'])} | "
                f"{r['entropy_final']:.3f} | {100*r['eval_success_rate']:.1f}% ({r['eval_targets']}/{r['eval_attempts']}) | "
                f"{r['eval_collisions']} / {r['eval_timeouts']} | {r['eval_steps_per_target']:.1f} |\n")
PY
echo "results: $out/table.md"
