#!/usr/bin/env bash
#! The LiDAR-spec study (§2.5, §3), rerun as one `launcher sweep`: a grid over the LiDAR specs
#! (env=configs/lidar/<spec>.toml) x STUDY_SEEDS seeds, each trained for 180,000 env steps with the
#! default run (the study's room, DQN) and evaluated with the study's protocol on the training room
#! and, for approach A, on the unseen static and dynamic worlds. Writes OUT_DIR/results.jsonl
#! (one line per spec, seed and world), study-train.json, table.md (mean ± 95% interval over the
#! seeds), fig5.png/.svg, plots-<spec>/ (first seed) and the sweep's sweep.json and sweep.md.
#! Usage: scripts/lidar-study.sh [OUT_DIR=docs/results/lidar-study] [SPEC ...]
#! (default specs: A1..A5 B1..B5 C2..C5; B1 = C1 and B5 = C5, §2.5.3)
#! Env: STUDY_ENV_STEPS (180000), STUDY_ACTORS (2), STUDY_SEED (first seed, 1), STUDY_SEEDS (1),
#!      STUDY_PARALLEL (trainings at once; default: the sweep's, cores / (actors + 1)),
#!      STUDY_SWEEP_DIR (the cells' run directories, default runs/lidar-study-<OUT_DIR name>; rerun
#!      the script to resume: finished cells are skipped), LAUNCHER (target/release/launcher).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:-docs/results/lidar-study}"; shift || true
specs=("$@"); [[ ${#specs[@]} -eq 0 ]] && specs=(A1 A2 A3 A4 A5 B1 B2 B3 B4 B5 C2 C3 C4 C5)
steps="${STUDY_ENV_STEPS:-180000}"; actors="${STUDY_ACTORS:-2}"; seed="${STUDY_SEED:-1}"
seeds="${STUDY_SEEDS:-1}"
sweep_dir="${STUDY_SWEEP_DIR:-runs/lidar-study-$(basename "$out")}"
L="${LAUNCHER:-target/release/launcher}"
[[ -x "$L" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
mkdir -p "$out"
envs=(); a_specs=()
for spec in "${specs[@]}"; do
    cfg="configs/lidar/$spec.toml"
    [[ -f "$cfg" ]] || { echo "no LiDAR spec $cfg" >&2; exit 1; }
    envs+=("$cfg"); [[ "$spec" == A* ]] && a_specs+=("$spec")
done
evals=(--eval-world train)
[[ ${#a_specs[@]} -gt 0 ]] && evals+=(--eval-world "unseen-static,unseen-dynamic@env=$(IFS=,; echo "${a_specs[*]}")")
par=(); [[ -n "${STUDY_PARALLEL:-}" ]] && par=(--parallel "$STUDY_PARALLEL")
rc=0
"$L" sweep --out "$sweep_dir" --actors "$actors" --seeds "$seeds" --seed-base "$seed" "${par[@]}" \
    --grid "env=$(IFS=,; echo "${envs[*]}")" "${evals[@]}" \
    --set run.name=study --set run.max_env_steps="$steps" --set run.target_success=0 \
    --set run.max_seconds=900 || rc=$?
# 1: some cells failed (listed in sweep.json); the others are still reported. 2: bad arguments.
[[ $rc -eq 0 || $rc -eq 1 ]] || exit "$rc"
cp "$sweep_dir/sweep.json" "$sweep_dir/sweep.md" "$out/"
python3 - "$sweep_dir" "$out" <<'PY'
import json, sys
sweep_dir, out = sys.argv[1:3]
s = json.load(open(f"{sweep_dir}/sweep.json"))
def sat(cell):
    # Env steps until the training's mean episode length first reached 495 (Fig. 3).
    try:
        for l in open(f"{sweep_dir}/{cell['run_dir']}/throughput.jsonl"):
            d = json.loads(l)
            if d.get("ep_len") is not None and d["ep_len"] >= 495:
                return d.get("actor_env_steps")
    except OSError:
        pass
    return None
points = {p["name"]: p for p in s["points"]}
rows, sats = [], {}
for c in s["cells"]:
    if c["status"] != "done":
        continue
    spec, m = points[c["point"]]["values"]["env"], c["metrics"]
    sats.setdefault(spec, []).append(sat(c))
    for w in s["eval_worlds"]:
        if f"{w}.success_rate" not in m:
            continue
        g = lambda k: m[f"{w}.{k}"]
        rows.append({"spec": spec, "seed": c["seed"], "world": w, "train_wall_s": m["elapsed_s"],
                     "success_rate": g("success_rate"), "total_score": g("total_score"),
                     "collisions": int(g("collisions")), "timeouts": int(g("timeouts")),
                     "steps_per_target": g("steps_per_target"), "attempts": int(g("attempts")),
                     "env_steps_to_ep_len_495": sats[spec][-1]})
with open(f"{out}/results.jsonl", "w") as f:
    f.writelines(json.dumps(r) + "\n" for r in rows)
train = [p for p in s["points"] if "train.success_rate" in p["metrics"]]
json.dump([{"spec": p["label"], "success_rate": p["metrics"]["train.success_rate"]["mean"],
            "total_score": p["metrics"]["train.total_score"]["mean"]} for p in train],
          open(f"{out}/study-train.json", "w"), indent=1)
def show(st, fmt, scale=1.0, single=None):
    v = (single if st["ci95"] is None and single else fmt) % (scale * st["mean"])
    return v if st["ci95"] is None else f"{v} ± {fmt % (scale * st['ci95'])}"
with open(f"{out}/table.md", "w") as f:
    f.write(f"Seeds: {', '.join(map(str, s['seeds']))}; each value is the mean over the seeds, ± the 95% interval (Student's t) when there are several.\n\n")
    f.write("| spec | world | seeds | success rate | total score | collisions | time-outs | steps/target | env steps to ep len 495 | training wall-clock |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    for p in s["points"]:
        spec = p["values"]["env"]
        reached = [x for x in sats.get(spec, []) if x is not None]
        sat_txt = "-" if not reached else f"{sum(reached) / len(reached):.0f}" + ("" if len(reached) == p["n"] else f" ({len(reached)}/{p['n']} seeds)")
        for w in s["eval_worlds"]:
            m = p["metrics"]
            if f"{w}.success_rate" not in m:
                continue
            f.write(f"| {spec} | {w} | {p['n']} | {show(m[f'{w}.success_rate'], '%.1f', 100)}% | {show(m[f'{w}.total_score'], '%.0f')} | "
                    f"{show(m[f'{w}.collisions'], '%.1f', single='%.0f')} | {show(m[f'{w}.timeouts'], '%.1f', single='%.0f')} | {show(m[f'{w}.steps_per_target'], '%.1f')} | "
                    f"{sat_txt} | {show(m['elapsed_s'], '%.0f')} s |\n")
PY
for spec in "${specs[@]}"; do
    "$L" plot "$sweep_dir/cells/env=${spec}__seed=$seed" --out "$out/plots-$spec" > /dev/null 2>&1 || true
done
"$L" plot-study "$sweep_dir/sweep.json" --out "$out/fig5" > /dev/null 2>&1 || true
echo "results: $out/table.md (cells: $sweep_dir)"
exit "$rc"
