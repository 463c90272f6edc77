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
#!      the script to resume: finished cells are skipped), LAUNCHER (target/release/launcher),
#!      STUDY_CONFIG (a config file instead of the embedded default run, e.g. the study's own
#!      regime: STUDY_CONFIG=configs/profiles/paper.toml STUDY_ACTORS=1 STUDY_PARALLEL=2),
#!      STUDY_SET (more KEY=VALUE overrides, space-separated), STUDY_MAX_SECONDS (900 per cell),
#!      STUDY_REGIME (the regime's description for provenance.json), STUDY_NOTE (anything else
#!      a reader should know about the run, e.g. other load on the machine).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:-docs/results/lidar-study}"; shift || true
specs=("$@"); [[ ${#specs[@]} -eq 0 ]] && specs=(A1 A2 A3 A4 A5 B1 B2 B3 B4 B5 C2 C3 C4 C5)
steps="${STUDY_ENV_STEPS:-180000}"; actors="${STUDY_ACTORS:-2}"; seed="${STUDY_SEED:-1}"
seeds="${STUDY_SEEDS:-1}"; max_s="${STUDY_MAX_SECONDS:-900}"
cfg_args=(); [[ -n "${STUDY_CONFIG:-}" ]] && cfg_args=(--config "$STUDY_CONFIG")
for kv in ${STUDY_SET:-}; do cfg_args+=(--set "$kv"); done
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
started_utc="$(date -u '+%Y-%m-%d %H:%M')"; t0=$(date +%s)
"$L" sweep --out "$sweep_dir" --actors "$actors" --seeds "$seeds" --seed-base "$seed" "${par[@]}" \
    --grid "env=$(IFS=,; echo "${envs[*]}")" "${evals[@]}" "${cfg_args[@]}" \
    --set run.name=study --set run.max_env_steps="$steps" --set run.target_success=0 \
    --set run.max_seconds="$max_s" || rc=$?
# 1: some cells failed (listed in sweep.json); the others are still reported. 2: bad arguments.
[[ $rc -eq 0 || $rc -eq 1 ]] || exit "$rc"
cp "$sweep_dir/sweep.json" "$sweep_dir/sweep.md" "$out/"
# When, where and how (scripts/lidar-report.py reads it; a resumed sweep's wall time is this
# invocation's only).
STARTED="$started_utc" WALL=$(( $(date +%s) - t0 )) SEED="$seed" SEEDS="$seeds" \
CMD="STUDY_CONFIG=${STUDY_CONFIG:-} STUDY_SET='${STUDY_SET:-}' STUDY_ENV_STEPS=$steps STUDY_ACTORS=$actors STUDY_SEED=$seed STUDY_SEEDS=$seeds STUDY_PARALLEL=${STUDY_PARALLEL:-} scripts/lidar-study.sh $out ${specs[*]}" \
REGIME="${STUDY_REGIME:-${STUDY_CONFIG:-the embedded default run}}" NOTE="${STUDY_NOTE:-}" python3 - "$out" <<'PY'
import json, os, subprocess, sys
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
mem = next((int(l.split()[1]) // (1024 * 1024) for l in open("/proc/meminfo") if l.startswith("MemTotal")), 0)
e = os.environ
json.dump({"seed": int(e["SEED"]), "seeds": int(e["SEEDS"]), "command": e["CMD"],
           "started_utc": e["STARTED"],
           "ended_utc": subprocess.run(["date", "-u", "+%Y-%m-%d %H:%M"], capture_output=True, text=True).stdout.strip(),
           "study_wall_s": int(e["WALL"]),
           "machine": f"x86-64, {os.cpu_count()} vCPU ({cpu}), {mem} GiB, no GPU",
           "regime": e["REGIME"], "note": e.get("NOTE", "")}, open(f"{sys.argv[1]}/provenance.json", "w"), indent=2)
PY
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
def terms(cell, world):
    # The total score split into the reward's terms (progress, goal, obstacle, collision).
    try:
        return json.load(open(f"{sweep_dir}/{cell['run_dir']}/eval/eval-{world}.json")).get("score_terms")
    except OSError:
        return None
def greedy_sat(cell):
    # The same criterion on greedy episodes (eval.greedy_episodes > 0): env steps of the first
    # evaluation whose greedy training-rule episodes averaged >= 495 steps.
    try:
        for l in open(f"{sweep_dir}/{cell['run_dir']}/evals.jsonl"):
            d = json.loads(l)
            if d.get("greedy_ep_len") is not None and d["greedy_ep_len"] >= 495:
                return d.get("env_steps")
    except OSError:
        pass
    return None
points = {p["name"]: p for p in s["points"]}
rows, sats, gsats = [], {}, {}
for c in s["cells"]:
    if c["status"] != "done":
        continue
    spec, m = points[c["point"]]["values"]["env"], c["metrics"]
    sats.setdefault(spec, []).append(sat(c))
    gsat = greedy_sat(c)
    gsats.setdefault(spec, []).append(gsat)
    for w in s["eval_worlds"]:
        if f"{w}.success_rate" not in m:
            continue
        g = lambda k: m[f"{w}.{k}"]
        rows.append({"spec": spec, "seed": c["seed"], "world": w, "train_wall_s": m["elapsed_s"],
                     "success_rate": g("success_rate"), "total_score": g("total_score"),
                     "collisions": int(g("collisions")), "timeouts": int(g("timeouts")),
                     "steps_per_target": g("steps_per_target"), "attempts": int(g("attempts")),
                     "score_terms": terms(c, w),
                     "env_steps_to_ep_len_495": sats[spec][-1],
                     "env_steps_to_greedy_ep_len_495": gsat})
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
    f.write("| spec | world | seeds | success rate | total score | collisions | time-outs | steps/target | env steps to ep len 495 | same, greedy episodes | training wall-clock |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    def mean_of(xs, n):
        reached = [x for x in xs if x is not None]
        return "-" if not reached else f"{sum(reached) / len(reached):.0f}" + ("" if len(reached) == n else f" ({len(reached)}/{n} seeds)")
    for p in s["points"]:
        spec = p["values"]["env"]
        sat_txt = mean_of(sats.get(spec, []), p["n"]) + " | " + mean_of(gsats.get(spec, []), p["n"])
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
# Compact per-cell learning curves (curves.jsonl) for Fig. 3 and the report's seconds-to-saturation.
python3 scripts/lidar-curves.py "$sweep_dir" "$out" || rc=1
echo "results: $out/table.md (cells: $sweep_dir)"
exit "$rc"
