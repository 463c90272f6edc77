#!/usr/bin/env bash
#! The LiDAR-spec study (§2.5, §3), rerun: trains each spec for 180,000 env steps with the
#! default run (the study's room, DQN), evaluates it with the study's protocol on the training room
#! and, for approach A, on the unseen static and dynamic worlds, and writes a JSON and Markdown
#! summary.
#! Usage: scripts/lidar-study.sh [OUT_DIR=docs/results/lidar-study] [SPEC ...]
#! (default specs: the 13 distinct ones, A1..A5 B1..B5 C2..C5; B1 = C1 and B5 = C5, §2.5.3)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:-docs/results/lidar-study}"; shift || true
specs=("$@"); [[ ${#specs[@]} -eq 0 ]] && specs=(A1 A2 A3 A4 A5 B1 B2 B3 B4 B5 C2 C3 C4 C5)
steps="${STUDY_ENV_STEPS:-180000}"; actors="${STUDY_ACTORS:-2}"; seed="${STUDY_SEED:-1}"
mkdir -p "$out"
runs="$(mktemp -d /tmp/navfleet-study.XXXXXX)"
L=target/release/launcher
[[ -x "$L" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
results="$out/results.jsonl"
: > "$results"
for spec in "${specs[@]}"; do
    cfg="configs/lidar/$spec.toml"
    [[ -f "$cfg" ]] || { echo "no LiDAR spec $cfg" >&2; exit 1; }
    run="$runs/$spec"
    start=$(date +%s.%N)
    "$L" train --actors "$actors" --env "$cfg" --run-dir "$run" \
        --set run.name="study-$spec" --set run.seed="$seed" --set run.max_env_steps="$steps" \
        --set run.target_success=0 --set run.max_seconds=900 > "$run.log" 2>&1 \
        || { echo "training $spec failed, see $run.log" >&2; exit 1; }
    train_s=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$start" "$(date +%s.%N)")
    worlds=(train); [[ "$spec" == A* ]] && worlds=(train unseen-static unseen-dynamic)
    for w in "${worlds[@]}"; do
        line=$("$L" eval --checkpoint "$run" --world "$w" --no-trajectory --out "$run/eval" 2>>"$run.log" | grep '^EVAL')
        python3 - "$spec" "$w" "$train_s" "$run" "$line" >> "$results" <<'PY'
import json, sys
spec, world, train_s, run, line = sys.argv[1:6]
kv = dict(p.split("=", 1) for p in line.split()[1:])
curve = []
try:
    for l in open(f"{run}/throughput.jsonl"):
        d = json.loads(l)
        curve.append((d.get("actor_env_steps"), d.get("ep_len")))
except OSError:
    pass
sat = next((s for s, e in curve if e is not None and e >= 495), None)
print(json.dumps({"spec": spec, "world": world, "train_wall_s": float(train_s),
                  "success_rate": float(kv["success_rate"]), "total_score": float(kv["total_score"]),
                  "collisions": int(kv["collisions"]), "timeouts": int(kv["timeouts"]),
                  "steps_per_target": float(kv["steps_per_target"]), "attempts": int(kv["attempts"]),
                  "env_steps_to_ep_len_495": sat}))
PY
    done
    echo "$spec done in ${train_s} s: $(grep "\"$spec\"" "$results" | python3 -c "import sys, json; print(', '.join('%s %.3f' % (d['world'], d['success_rate']) for d in map(json.loads, sys.stdin)))")"
    "$L" plot "$run" --out "$out/plots-$spec" > /dev/null 2>&1 || true
done
python3 - "$results" "$out" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
train = [r for r in rows if r["world"] == "train"]
json.dump([{"spec": r["spec"], "success_rate": r["success_rate"], "total_score": r["total_score"]} for r in train],
          open(f"{sys.argv[2]}/study-train.json", "w"), indent=1)
with open(f"{sys.argv[2]}/table.md", "w") as f:
    f.write("| spec | world | success rate | total score | collisions | time-outs | steps/target | env steps to ep len 495 | training wall-clock |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n")
    for r in rows:
        f.write(f"| {r['spec']} | {r['world']} | {100*r['success_rate']:.1f}% | {r['total_score']:.0f} | {r['collisions']} | {r['timeouts']} | {r['steps_per_target']:.1f} | {r['env_steps_to_ep_len_495'] or '-'} | {r['train_wall_s']:.0f} s |\n")
PY
"$L" plot-study "$out/study-train.json" --out "$out/fig5" > /dev/null 2>&1 || true
echo "results: $out/table.md"
