#!/usr/bin/env bash
#! Where Table 5-style scores come from: each run's checkpoint is evaluated
#! greedily with the study's protocol (100 targets) on the unseen static and dynamic worlds under
#! `carry` (the score definition that matches Table 5), once with the obstacle sum over the observed
#! readings (`observed`, navfleet's default) and once over every cast ray (`all_rays`). The greedy
#! trajectories are the same in both (the reward does not steer a trained policy); only the summed
#! reward and its terms (progress, goal, obstacle, collision: the evaluation files' `score_terms`)
#! differ. Prints a markdown table; SCORES_JSONL=FILE also appends one JSON line per run, world and
#! reading (docs/results/score-terms.jsonl feeds scripts/lidar-report.py).
#!
#! Usage: scripts/score-terms.sh RUN_DIR...   (release binaries: cargo build --release --workspace --bins)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[[ $# -gt 0 ]] || { echo "usage: scripts/score-terms.sh RUN_DIR..." >&2; exit 2; }
L="${LAUNCHER:-target/release/launcher}"
tmp="$(mktemp -d /tmp/navfleet-terms.XXXXXX)"
trap 'rm -rf "$tmp"' EXIT
echo "| run | world | readings | collisions | progress | goal | obstacle | total |"
echo "|---|---|---|---:|---:|---:|---:|---:|"
for run in "$@"; do
    name="$(basename "$run")"
    for key in progress_across_targets readings; do
        grep -q "^$key = " "$run/config.toml" || { echo "$run/config.toml has no $key (older run)" >&2; exit 1; }
    done
    for readings in observed all_rays; do
        sed -e 's/^progress_across_targets = .*/progress_across_targets = "carry"/' \
            -e "s/^readings = .*/readings = \"$readings\"/" "$run/config.toml" >"$tmp/$name-$readings.toml"
        for world in unseen-static unseen-dynamic; do
            out="$tmp/$name/$world-$readings"
            mkdir -p "$out"
            "$L" eval --checkpoint "$run" --world "$world" --config "$tmp/$name-$readings.toml" \
                --no-trajectory --out "$out" >/dev/null 2>"$tmp/eval.log" \
                || { cat "$tmp/eval.log" >&2; exit 1; }
            python3 - "$out" "$name" "$world" "$readings" "${SCORES_JSONL:-}" <<'PY'
import glob, json, sys
out, name, world, readings, jsonl = sys.argv[1:]
d = json.load(open(sorted(glob.glob(f"{out}/eval-*.json"))[-1]))
t = d["score_terms"]
print(f"| {name} | {world} | {readings} | {d['collisions']} | {t['progress']:,.1f} | {t['goal']:,.1f} "
      f"| {t['obstacle']:,.1f} | {d['total_score']:,.1f} |")
if jsonl:
    with open(jsonl, "a") as f:
        f.write(json.dumps({"run": name, "world": world, "readings": readings,
                            "success_rate": d["success_rate"], "collisions": d["collisions"],
                            "targets_reached": d["targets_reached"], "total_score": d["total_score"],
                            "score_terms": t}) + "\n")
PY
        done
    done
done
