#!/usr/bin/env bash
#! Does bf16 mixed precision hurt learning? Trains the default run's static room with A1 and A3
#! and the dynamic room (A3) for SEEDS seeds each, once with `learner.precision = fp32` and once
#! with `bf16_mixed`, the two alternating which goes first per seed so the machine's drift falls
#! on both alike; prints one markdown row per run (time to the stop line, best and last
#! evaluation, updates/s), the medians per world and precision, and draws both precisions'
#! learning curves per world (scripts/compare-curves.py, seconds on the x axis) into OUT_DIR.
#! On a CPU without native bf16 the bf16 runs measure software-converted bf16 (the doc's
#! "Learner precision" says what that costs); the script prints the CPU's features first.
#!
#! Usage: scripts/precision-study.sh SEEDS MAX_SECONDS OUT_DIR
#!   scripts/precision-study.sh 5 60 docs/results/precision
#! Needs the release binaries: cargo build --release --workspace --bins.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
seeds="${1:?usage: scripts/precision-study.sh SEEDS MAX_SECONDS OUT_DIR}"
max_s="${2:?usage: scripts/precision-study.sh SEEDS MAX_SECONDS OUT_DIR}"
out_dir="${3:?usage: scripts/precision-study.sh SEEDS MAX_SECONDS OUT_DIR}"
bin="${LAUNCHER:-target/release/launcher}"
[[ -x "$bin" ]] || { echo "precision-study.sh: $bin missing; build with cargo build --release --workspace --bins" >&2; exit 1; }
mkdir -p "$out_dir"
runs="$(mktemp -d /tmp/navfleet-precision.XXXXXX)"
echo "# precision study, $(date -u +%FT%TZ), $(nproc) cores, runs in $runs"
echo "# cpu: $(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1); flags:$(
    grep -m1 '^flags' /proc/cpuinfo | tr ' ' '\n' | grep -xE 'avx2|fma|avx512f|avx512_bf16|amx_bf16|amx_tile' | tr '\n' ' ')"
worlds=(a1 a3 dynamic)
declare -A env_args=(
    [a1]=""
    [a3]="--env configs/lidar/A3.toml"
    [dynamic]="--env configs/worlds/dynamic_room.toml --env configs/lidar/A3.toml"
)
echo
echo "| world | precision | seed | stop line | best eval | last eval | updates/s | chosen |"
echo "|---|---|---:|---:|---:|---:|---:|---|"
results="$runs/results.tsv"
: >"$results"
for w in "${worlds[@]}"; do
    for seed in $(seq 1 "$seeds"); do
        if (( seed % 2 )); then order=(fp32 bf16_mixed); else order=(bf16_mixed fp32); fi
        for p in "${order[@]}"; do
            d="$runs/$w-$p-s$seed"
            # shellcheck disable=SC2086 # env_args holds several words on purpose
            "$bin" --actors 2 --run-dir "$d" ${env_args[$w]} --set run.seed="$seed" \
                --set run.max_seconds="$max_s" --set learner.precision="$p" >"$d.log" 2>&1 || true
            python3 - "$d" "$w" "$p" "$seed" "$results" <<'EOF'
import json, re, sys
d, w, p, seed, results = sys.argv[1:]
def lines(name):
    try:
        return [json.loads(l) for l in open(f"{d}/{name}") if l.strip()]
    except OSError:
        return []
try:
    s = json.load(open(f"{d}/summary.json"))
except OSError:
    print(f"| {w} | {p} | {seed} | no summary.json (see {d}.log) | | | | |")
    sys.exit(0)
m = re.search(r"after ([0-9.]+) s", s["reason"])
t = float(m.group(1)) if s["reason"].startswith("target reached") and m else float("inf")
ev = [e["success_rate"] for e in lines("evals.jsonl")]
best = max(ev, default=float("nan"))
last = ev[-1] if ev else float("nan")
try:
    chosen = json.load(open(f"{d}/precision.json"))["chosen"]
except OSError:
    chosen = "?"
ups = s.get("updates_per_s_mean", 0)
open(results, "a").write(f"{w}\t{p}\t{seed}\t{t}\t{best}\t{last}\t{ups}\n")
stop = f"{t:.1f} s" if t != float("inf") else "not within the cap"
# The launcher's mean rates skip a 3 s warm-up, so a run that solves sooner has none.
ups_s = f"{ups:.0f}" if ups else "-"
print(f"| {w} | {p} | {seed} | {stop} | {best:.2f} | {last:.2f} | {ups_s} | {chosen} |")
EOF
        done
    done
done
echo
echo "| world | precision | solved | median stop line | median best eval | median updates/s (runs past the 3 s warm-up) |"
echo "|---|---|---:|---:|---:|---:|"
python3 - "$results" <<'EOF'
import statistics, sys
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]
def ups(rs):
    v = [float(r[6]) for r in rs if float(r[6]) > 0]
    return f"{statistics.median(v):.0f}" if v else "-"
for w in dict.fromkeys(r[0] for r in rows):
    for p in ("fp32", "bf16_mixed"):
        rs = [r for r in rows if r[0] == w and r[1] == p]
        if not rs:
            continue
        t = [float(r[3]) for r in rs]
        solved = sum(x != float("inf") for x in t)
        med = statistics.median(t)
        med_s = f"{med:.1f} s" if med != float("inf") else "not within the cap"
        print(f"| {w} | {p} | {solved} of {len(rs)} | {med_s} | "
              f"{statistics.median(float(r[4]) for r in rs):.2f} | "
              f"{ups(rs)} |")
EOF
for w in "${worlds[@]}"; do
    fp=$(ls -d "$runs/$w-fp32-s"* 2>/dev/null | grep -v '\.log$' | paste -sd, -)
    bf=$(ls -d "$runs/$w-bf16_mixed-s"* 2>/dev/null | grep -v '\.log$' | paste -sd, -)
    [[ -n "$fp" && -n "$bf" ]] || continue
    echo
    echo "## learning curves, $w ($out_dir/curves-$w.svg)"
    CURVES_X=time python3 scripts/compare-curves.py "$out_dir/curves-$w.svg" fp32="$fp" bf16_mixed="$bf"
done
