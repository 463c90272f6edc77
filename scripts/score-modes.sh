#!/usr/bin/env bash
#! Table 5-style scores of trained runs under both readings of the progress term across targets
#! (`env.reward.progress_across_targets` = reset, navfleet's default, or carry): each
#! run's checkpoint is evaluated greedily with the study's protocol (100 targets) on the three
#! worlds, once with the run's own config and once with the same config set to carry. The
#! trajectories are identical (the policy is greedy and the reward does not steer it); only the
#! summed reward differs. Prints a markdown table.
#!
#! Usage: scripts/score-modes.sh RUN_DIR...   (release binaries: cargo build --release --workspace --bins)
#! SCORES_JSONL=FILE also appends one JSON line per run and world to FILE (the data the lidar-study
#! report's score table is generated from, scripts/lidar-report.py).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[[ $# -gt 0 ]] || { echo "usage: scripts/score-modes.sh RUN_DIR..." >&2; exit 2; }
tmp="$(mktemp -d /tmp/navfleet-scores.XXXXXX)"
echo "| run | world | success | collisions | score, reset | score, carry | carry per target |"
echo "|---|---|---:|---:|---:|---:|---:|"
for run in "$@"; do
    name="$(basename "$run")"
    grep -q 'progress_across_targets' "$run/config.toml" \
        || { echo "$run/config.toml has no progress_across_targets (older run)" >&2; exit 1; }
    sed 's/^progress_across_targets = .*/progress_across_targets = "carry"/' "$run/config.toml" >"$tmp/$name-carry.toml"
    sed 's/^progress_across_targets = .*/progress_across_targets = "reset"/' "$run/config.toml" >"$tmp/$name-reset.toml"
    for world in train unseen-static unseen-dynamic; do
        for mode in reset carry; do
            mkdir -p "$tmp/$name/$world-$mode"
            target/release/launcher eval --checkpoint "$run" --world "$world" --config "$tmp/$name-$mode.toml" \
                --no-trajectory --out "$tmp/$name/$world-$mode" >/dev/null 2>"$tmp/eval.log" \
                || { cat "$tmp/eval.log" >&2; exit 1; }
        done
        python3 - "$tmp/$name/$world" "$name" "$world" "${SCORES_JSONL:-}" <<'EOF'
import glob, json, sys
base, name, world, jsonl = sys.argv[1:]
def report(mode):
    path = sorted(glob.glob(f"{base}-{mode}/eval-*.json"))[-1]
    d = json.load(open(path))
    return d.get("report", d)
r, c = report("reset"), report("carry")
per = c["total_score"] / max(c["targets_reached"], 1)
print(f"| {name} | {world} | {r['success_rate']:.3f} | {r['collisions']} | {r['total_score']:,.1f} "
      f"| {c['total_score']:,.1f} | {per:.1f} |")
if jsonl:
    with open(jsonl, "a") as f:
        f.write(json.dumps({"run": name, "world": world, "success_rate": r["success_rate"],
                            "collisions": r["collisions"], "targets_reached": c["targets_reached"],
                            "score_reset": r["total_score"], "score_carry": c["total_score"]}) + "\n")
EOF
    done
done
rm -rf "$tmp"
