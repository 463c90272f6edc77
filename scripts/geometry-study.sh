#!/usr/bin/env bash
#! Sensitivity of the LiDAR-spec study to the geometry it does not state: A1, B3
#! and C3 trained under the study's own regime (configs/profiles/paper.toml) for 180,000 env steps
#! in the training room made harder one way at a time, then evaluated in it (§3.2 protocol):
#!   r025     robot radius 0.25 m instead of 0.15 m (env.robot.radius)
#!   gaps050  the four closest obstacle pairs 0.5 m apart instead of 0.90-0.94 m
#!            (configs/geometry/gaps_050.toml)
#!   clear005 targets 0.05 m from obstacles at least instead of 0.3 m (env.episode.target_clearance)
#! The unchanged room is the paper-regime study's own cells (docs/results/lidar-study-paper*/).
#! Writes OUT_DIR/results.jsonl (one line per spec, geometry and seed: success, collisions, score,
#! env steps to the saturation criterion on training and on greedy episodes, wall-clock),
#! curves.jsonl (scripts/lidar-curves.py), sweep.json, sweep.md and provenance.json.
#! Usage: scripts/geometry-study.sh [OUT_DIR=docs/results/geometry-study]
#! Env: GEOMETRY_SEEDS (1), GEOMETRY_PARALLEL (2: a paper-regime training is one learner core and a
#!      light actor), LAUNCHER (target/release/launcher).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:-docs/results/geometry-study}"
L="${LAUNCHER:-target/release/launcher}"
[[ -x "$L" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
sweep_dir="runs/geometry-study-$(basename "$out")"
mkdir -p "$out"
started="$(date -u '+%Y-%m-%d %H:%M')"; t0=$(date +%s)
rc=0
"$L" sweep --out "$sweep_dir" --actors 1 --seeds "${GEOMETRY_SEEDS:-1}" --parallel "${GEOMETRY_PARALLEL:-2}" \
    --config configs/profiles/paper.toml \
    --grid "env=configs/lidar/A1.toml,configs/lidar/B3.toml,configs/lidar/C3.toml" \
    --grid "geometry=r025{env.robot.radius=0.25},gaps050{env=configs/geometry/gaps_050.toml},clear005{env.episode.target_clearance=0.05}" \
    --eval-world train --set run.name=geometry --set run.target_success=0 --set run.max_seconds=1800 || rc=$?
[[ $rc -eq 0 || $rc -eq 1 ]] || exit "$rc"
cp "$sweep_dir/sweep.json" "$sweep_dir/sweep.md" "$out/"
python3 scripts/lidar-curves.py "$sweep_dir" "$out" >/dev/null
STARTED="$started" WALL=$(( $(date +%s) - t0 )) python3 - "$sweep_dir" "$out" <<'PY'
import json, os, subprocess, sys
sweep_dir, out = sys.argv[1:3]
s = json.load(open(f"{sweep_dir}/sweep.json"))
points = {p["name"]: p for p in s["points"]}
def first(path, key, field):
    try:
        for l in open(path):
            d = json.loads(l)
            if d.get(key) is not None and d[key] >= 495:
                return d.get(field)
    except OSError:
        pass
    return None
rows = []
for c in s["cells"]:
    if c["status"] != "done":
        continue
    run, v, m = f"{sweep_dir}/{c['run_dir']}", points[c["point"]]["values"], c["metrics"]
    rows.append({"spec": v["env"], "geometry": v["geometry"], "seed": c["seed"],
                 "success_rate": m["train.success_rate"], "collisions": int(m["train.collisions"]),
                 "timeouts": int(m["train.timeouts"]), "total_score": m["train.total_score"],
                 "train_wall_s": m["elapsed_s"],
                 "env_steps_to_ep_len_495": first(f"{run}/throughput.jsonl", "ep_len", "actor_env_steps"),
                 "env_steps_to_greedy_ep_len_495": first(f"{run}/evals.jsonl", "greedy_ep_len", "env_steps")})
with open(f"{out}/results.jsonl", "w") as f:
    f.writelines(json.dumps(r) + "\n" for r in rows)
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
e = os.environ
json.dump({"command": "scripts/geometry-study.sh " + out, "started_utc": e["STARTED"],
           "ended_utc": subprocess.run(["date", "-u", "+%Y-%m-%d %H:%M"], capture_output=True, text=True).stdout.strip(),
           "study_wall_s": int(e["WALL"]), "machine": f"x86-64, {os.cpu_count()} vCPU ({cpu}), no GPU"},
          open(f"{out}/provenance.json", "w"), indent=2)
print(f"{len(rows)} cells -> {out}/results.jsonl")
PY
exit "$rc"
