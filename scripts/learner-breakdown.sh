#!/usr/bin/env bash
#! Where the learner's time goes inside the default run: runs `launcher --actors 2` on
#! the release binaries RUNS times (seeds 1..RUNS), summarises each run's metrics.jsonl time_* and
#! cpu_* fields over its training windows (updates > 0), and runs learner-bench's standalone DQN
#! case in between, so the in-system updates/s is compared with the same hour's standalone figure.
#!
#! Usage: scripts/learner-breakdown.sh [RUNS] [extra launcher args, e.g. --set run.max_seconds=30]
#! Needs: cargo build --release --workspace --bins (and LIBTORCH set, see scripts/bootstrap-libtorch.sh)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
runs="${1:-3}"
shift || true
out="$(mktemp -d /tmp/nf-breakdown.XXXX)"
echo "runs in $out"
# learner-bench's standalone Learner DQN at the default run's shapes (A1: obs 4, 5 actions; the
# default batch, 128 in the fast regime; BATCH=256 for runs with the old default).
batch="${BATCH:-128}"
bench() {
    local line
    line=$(./target/release/learner-bench --repeats 3 --updates 300 --threads 1 --cases dqn \
        --obs-dim 4 --n-actions 5 --batch "$batch" 2>&1 | grep "Learner DQN standalone" || true)
    echo "bench $1: ${line:-learner-bench printed no result}"
}
for seed in $(seq 1 "$runs"); do
    bench "before run $seed"
    ./target/release/launcher --actors 2 --run-dir "$out/run$seed" --set run.seed="$seed" "$@" \
        >"$out/run$seed.log" 2>&1 || { echo "run $seed failed, see $out/run$seed.log"; exit 1; }
    python3 - "$out/run$seed" <<'EOF'
import json, sys, statistics
run = sys.argv[1]
lines = [json.loads(l) for l in open(f"{run}/metrics.jsonl") if l.strip()]
train = [l for l in lines if l.get("updates_per_s", 0) > 0 and "time_update" in l]
if not train:
    sys.exit(f"{run}: no training windows")
keys = sorted(k for k in train[0] if k.startswith(("time_", "cpu_")) and k != "time_s")
mean = lambda k: statistics.fmean(l[k] for l in train)
summary = json.load(open(f"{run}/summary.json"))
import re
m = re.search(r"after ([0-9.]+) s", summary["reason"])
print(f"{run}: {len(train)} windows, updates/s {mean('updates_per_s'):.1f} "
      f"(median {statistics.median(l['updates_per_s'] for l in train):.1f}), "
      f"stop line after {m.group(1) if m else '-'} s (with shutdown {summary['elapsed_s']:.1f} s): "
      f"{summary['reason'][:40]}")
print("  " + "  ".join(f"{k}={mean(k):.3f}" for k in keys))
EOF
done
bench "after the runs"
