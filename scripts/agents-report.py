#!/usr/bin/env python3
#! docs/results/agents.md from the data of scripts/agents-study.sh.
#!
#!   python3 scripts/agents-report.py collect OUT   # OUT's cells -> docs/results/agents/cells.jsonl (its agents only)
#!   python3 scripts/agents-report.py [--check]     # cells.jsonl -> docs/results/agents.md
#!   python3 scripts/agents-report.py rebaseline CKPT  # re-measure the generated worlds' baseline
#!
#! `collect` keeps one compact line per trained cell (the part, the grid point, the seed, how the
#! run ended, when it met its criterion, and every evaluation), so the report is regenerated from
#! committed data; `--check` exits 1 if agents.md is not what the data gives. `rebaseline` runs
#! `launcher eval --scenarios` with CKPT (any checkpoint of the same LiDAR: the baseline does not
#! read the policy) on each generated-worlds cell's scenarios and seed, and replaces only that
#! cell's pure-pursuit summary, marking it with the revision that measured it: the baseline's
#! code can change without retraining the agents.
import glob
import json
import math
import os
import re
import statistics
import sys

sys.path.insert(0, os.path.dirname(__file__))
from reportlib import write_or_check  # noqa: E402

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), ".."))
DATA = os.path.join(ROOT, "docs/results/agents/cells.jsonl")
REPORT = os.path.join(ROOT, "docs/results/agents.md")
PARTS = ["dynamic", "unseen", "specs", "pointpairs", "generated"]
# Two-sided 95% Student t quantiles by degrees of freedom (seeds - 1).
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def collect(out):
    rows = []
    for part in PARTS:
        sweep = load(os.path.join(out, part, "sweep.json"))
        if sweep is None:
            continue
        for c in sweep["cells"]:
            d = os.path.join(out, part, c["run_dir"])
            summary = load(os.path.join(d, "summary.json")) or {}
            target = load(os.path.join(d, "target.json"))
            run = load(os.path.join(d, "run.json")) or {}
            cpu = run.get("cpu") or {}
            reason = summary.get("reason", c.get("status", ""))
            m = re.search(r"after ([0-9.]+) s", reason)
            row = {
                "part": part,
                "point": c["point"],
                "seed": c["seed"],
                "status": c["status"],
                "solved": reason.startswith("target reached"),
                "reason": reason,
                "seconds_to_target": float(m.group(1)) if m and reason.startswith("target") else None,
                "env_steps_at_target": target["env_steps"] if target else None,
                "env_steps": c.get("metrics", {}).get("env_steps"),
                "elapsed_s": c.get("metrics", {}).get("elapsed_s"),
                "evals": {},
                "scenarios": {},
                "started_unix_s": run.get("started_unix_s"),
                "git_revision": run.get("git_revision"),
                "cpu": f"{cpu.get('model', '?')}, {cpu.get('logical_cores', '?')} cores, "
                       + " ".join(cpu.get("features", [])),
            }
            for f in sorted(glob.glob(os.path.join(d, "eval", "eval-*.json"))):
                e = load(f) or {}
                world = os.path.basename(f)[len("eval-"):-len(".json")]
                row["evals"][world] = {k: e.get(k) for k in
                                       ["success_rate", "targets_reached", "attempts", "collisions",
                                        "timeouts", "steps_per_target", "completed"]}
            for f in sorted(glob.glob(os.path.join(d, "eval-*", "scenarios-*.json"))):
                s = load(f) or {}
                which = os.path.basename(os.path.dirname(f))[len("eval-"):]
                row["scenarios"][which] = s
            rows.append(row)
    # A study of some agents replaces those agents' rows (per part and grid point) and keeps the
    # others', so one agent can be added or re-run without re-running the rest.
    fresh = {(r["part"], r["point"]) for r in rows}
    kept = []
    if os.path.exists(DATA):
        with open(DATA) as f:
            kept = [r for r in (json.loads(l) for l in f if l.strip())
                    if (r["part"], r["point"]) not in fresh]
    rows = kept + rows
    os.makedirs(os.path.dirname(DATA), exist_ok=True)
    tmp = DATA + ".tmp"
    with open(tmp, "w") as f:
        for r in rows:
            f.write(json.dumps(r, sort_keys=True) + "\n")
    os.replace(tmp, DATA)
    print(f"agents-report: {len(rows) - len(kept)} cells of "
          f"{', '.join(sorted(f'{a}/{b}' for a, b in fresh)) or 'nothing'} "
          f"(+{len(kept)} kept) -> {os.path.relpath(DATA, ROOT)}")


def wilson(k, n, z=1.96):
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (c - h, c + h)


def mean_ci(xs):
    """Mean and the half-width of its 95% t interval over seeds ('-' for one value)."""
    xs = [x for x in xs if x is not None]
    if not xs:
        return "-"
    m = statistics.mean(xs)
    if len(xs) < 2:
        return f"{m:.3g}"
    h = T95.get(len(xs) - 1, 1.96) * statistics.stdev(xs) / math.sqrt(len(xs))
    return f"{m:.3g} ± {h:.2g}"


def pooled(rows, world):
    """Targets reached / attempts summed over seeds, with a Wilson 95% interval."""
    k = sum(r["evals"][world]["targets_reached"] or 0 for r in rows if world in r["evals"])
    n = sum(r["evals"][world]["attempts"] or 0 for r in rows if world in r["evals"])
    if n == 0:
        return "-"
    lo, hi = wilson(k, n)
    return f"{100 * k / n:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}] ({k}/{n})"


def med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def fmt(x, spec):
    return "-" if x is None else format(x, spec)


def by_point(rows):
    """Rows by grid point, named without the axis prefixes (`agent=dqn__env=B1` -> `dqn, B1`)."""
    out = {}
    for r in rows:
        name = ", ".join(part.split("=", 1)[-1] for part in r["point"].split("__"))
        out.setdefault(name, []).append(r)
    return out


def report(rows):
    parts = {p: [r for r in rows if r["part"] == p] for p in PARTS}
    L = []
    w = L.append
    w("# Agents on the hard worlds")
    w("")
    starts = [r["started_unix_s"] for r in rows if r.get("started_unix_s")]
    when = "-"
    if starts:
        import time as _t
        fmt_t = lambda x: _t.strftime("%Y-%m-%d %H:%M", _t.gmtime(x))
        when = f"{fmt_t(min(starts))} to {fmt_t(max(starts))} UTC"
    cpus = sorted({r.get("cpu", "?") for r in rows})
    revs = sorted({(r.get("git_revision") or "?")[:7] for r in rows})
    w("Generated by `python3 scripts/agents-report.py` from `docs/results/agents/cells.jsonl`, the")
    w("data `scripts/agents-study.sh OUT` trains and evaluates (`agents-report.py collect OUT`")
    w("gathers it). Every cell is one training from one seed with `launcher --actors 2`.")
    w(f"Trained {when} on {'; '.join(cpus)} (the checkout's revision at each launch:")
    w(f"{', '.join(revs)}).")
    w("95% intervals are Student t over seeds for means and")
    w("Wilson over the pooled targets for success rates. Each section names the command that")
    w("reproduces it. Agents: `dqn` is the default run's DQN; `-history` adds earlier LiDAR")
    w("readings to the observation (`[env.observation]`, docs/config.md); `ppo` is")
    w("`learner.algo = \"ppo\"` with the settings in scripts/agents-study.sh.")
    w("")

    def solved_table(rows, worlds, criterion):
        w(f"| agent | criterion met ({criterion}) | seconds to it, median | env steps to it, median | "
          + " | ".join(f"greedy success, {x}" for x in worlds) + " |")
        w("|---|---:|---:|---:|" + "---:|" * len(worlds))
        for point, rs in by_point(rows).items():
            solved = [r for r in rs if r["solved"]]
            w(f"| {point} | {len(solved)} of {len(rs)} | {fmt(med([r['seconds_to_target'] for r in solved]), '.1f')} | "
              f"{fmt(med([r['env_steps_at_target'] for r in solved]), ',.0f')} | "
              + " | ".join(pooled(rs, x) for x in worlds) + " |")
        w("")

    if parts["dynamic"]:
        w("## The dynamic room")
        w("")
        w("`scripts/agents-study.sh OUT dynamic`: the LiDAR-spec study's room with 4 movers and")
        w("LiDAR A3, 5 seeds, 60 s cap, criterion greedy success >= 0.97 and mean training episode")
        w("length >= 485 (configs/worlds/dynamic_room.toml says why), each policy then evaluated in")
        w("the training room and in the unseen dynamic world (100 targets). Seconds are from")
        w("launch, while the study shared the two cores with other work; the same agents alone:")
        w("docs/benchmarks.md, \"Time to solve\".")
        w("")
        solved_table(parts["dynamic"], ["train", "unseen-dynamic"], "5 seeds")
    if parts["unseen"] or parts["dynamic"]:
        w("## The unseen dynamic world")
        w("")
        w("`scripts/agents-study.sh OUT unseen`: A1 and A3 trained in the dynamic room, with and")
        w("without one earlier reading, until greedy success >= 0.99 (and episodes >= 485; 120 s")
        w("cap), beside the dynamic room's cells above (criterion 0.97), evaluated in the LiDAR-spec")
        w("study's unseen dynamic world (Table 5 reports 100% for A1 there; under the study's own")
        w("regime navfleet's A1 reached 88.8%). `dqn-movers8` is the default run's DQN trained")
        w("for a fixed 60 s in the dynamic room with 8 movers instead of 4, so that episodes hold")
        w("more encounters to learn from. `dqn-history4` observes four earlier readings every 2")
        w("steps and the last command (the sparse specs' observation); `-60s` trains it for a")
        w("fixed 60 s instead of to the criterion. The goal is 99%; the failures are collisions")
        w("with movers.")
        w("")
        w("| agent | trained to | seeds | greedy success, unseen dynamic (pooled) | per seed |")
        w("|---|---|---:|---:|---|")
        def trained_to(k):
            if "movers8" in k:
                return "60 s among 8 movers"
            return "60 s" if k.endswith("-60s") else "0.99"
        groups = [(k, trained_to(k), v) for k, v in by_point(parts["unseen"]).items()]
        groups += [(f"A3, {k}", "0.97", v) for k, v in by_point(parts["dynamic"]).items()]
        for label, crit, rs in groups:
            per = ", ".join(f"{100 * r['evals']['unseen-dynamic']['success_rate']:.0f}%"
                            for r in rs if "unseen-dynamic" in r["evals"])
            w(f"| {label} | {crit} | {len(rs)} | {pooled(rs, 'unseen-dynamic')} | {per} |")
        w("")
    if parts["specs"]:
        w("## The LiDAR-spec study's sparse specs")
        w("")
        w("`scripts/agents-study.sh OUT specs`: B1 (one ray), B2, C2 (three rays), C3 (five rays) in")
        w("the training room, the default run (fast regime) with four earlier readings every 2")
        w("steps and the last command (`dqn-history`), and the same with eight times the updates per")
        w("env step (`dqn-history-rr8`: 1 per 8 instead of 1 per 64, so about 22,500 updates within")
        w("the budget instead of 2,800), stopped at the saturation criterion (greedy success >=")
        w("0.99 and mean episode length >= 495) or at 180,000 env steps. Without history, after")
        w("about 57 s of training each (far more env steps), the same specs ended at 55%, 76%,")
        w("63% and 74% greedy success (docs/results/lidar-study/table.md).")
        w("")
        w("| spec and agent | saturated within 180k env steps | env steps to it, median | greedy success after training (pooled) |")
        w("|---|---:|---:|---:|")
        for point, rs in by_point(parts["specs"]).items():
            solved = [r for r in rs if r["solved"]]
            w(f"| {point} | {len(solved)} of {len(rs)} | {fmt(med([r['env_steps_at_target'] for r in solved]), ',.0f')} | {pooled(rs, 'train')} |")
        w("")
    if parts["pointpairs"]:
        w("## The point-pairs paper's world")
        w("")
        w("`scripts/agents-study.sh OUT pointpairs`: random_000 (the holonomic robot, 36 LiDAR")
        w("points), DQN on the paper's observation with the paper's reward (`dqn`) and with -100")
        w("instead of -10 on a collision (`dqn-col100`: the paper's -0.1 per metre still to go,")
        w("every step, makes a collision at -10 the cheapest end of an episode whose goal is far),")
        w("120 s cap or greedy success >= 0.95, then 100 targets under the LiDAR-spec protocol (at")
        w("most 2000 attempts). The paper-faithful A2C reaches 1.8% to 32.4% there")
        w("(docs/results/pointpairs-a2c.md). The goal is 90%: not reached.")
        w("")
        solved_table(parts["pointpairs"], ["train"], "success >= 0.95")
    if parts["generated"]:
        w("## Generated cluttered worlds")
        w("")
        w("`scripts/agents-study.sh OUT generated`: 40 worlds of `launcher worlds generate --seed 1`")
        w("to train on (uniform starts and targets), 20 of `--seed 2` held out; LiDAR B5, DQN, 180 s")
        w("or greedy success >= 0.95; then `launcher eval --scenarios` on each set's start-to-goal")
        w("tasks, 3 repeats each, beside the A* pure-pursuit baseline (which plans on the whole map).")
        earlier = sorted({(r.get("git_revision") or "?")[:7] for r in parts["generated"]
                          if r["point"] == "agent=dqn-earlier-run"})
        if earlier:
            w("`dqn-earlier-run` is the same agent and seeds trained in an earlier session (revision")
            w(", ".join(f"`{v}`" for v in earlier) + "), kept beside the later `dqn`: with training")
            w("capped at 180 s, runs of one agent differ this much from run to run.")
        w("`dqn-local` is trained on short trips instead (targets 0.5 to 1.5 m from the robot,")
        w("`env.episode.target_max_distance`) for the whole 180 s. `dqn-guided` is trained as the")
        w("local planner itself (`env.episode.guide_lookahead = 1.0`: its target is the waypoint 1 m")
        w("along the A* path to each uniform target, and so is its periodic evaluation's), and")
        w("`dqn-guided-61` the same with a forward fan of 61 rays 3 degrees apart")
        w("(`configs/sensors/lidar-180-61.toml`); `dqn-360s` is `dqn` trained for 360 s; `dqn-col200` is")
        w("`dqn` with a collision costing 200 (`env.reward.collision_reward = -200`, the reach bonus)")
        w("instead of nothing. The rows \"A* waypoints\" are the")
        w("same checkpoints as the local planner of the baseline's A* path (`launcher eval")
        w("--guide-lookahead`, docs/worlds.md): the target is moved to the waypoint that far along")
        w("the path before every action; like the baseline, these agents know the map. `dqn` and")
        w("`dqn-col200` are evaluated so at several look-aheads (`GUIDE=\"1.0 1.5 2.0\"`): a look-ahead is to be")
        w("chosen on the training set's tasks, never on the held-out ones. The goal is")
        w("90% on the held-out set. Denser LiDARs, longer training trips and a narrower obstacle")
        w("term were tried at one seed each and did no better for the mapless agent")
        w("(docs/benchmarks.md, \"The hard worlds, second pass\").")
        w("")
        w("| agent | set | agent success (pooled, Wilson 95%) | agent SPL, mean over seeds | baseline success | baseline SPL |")
        w("|---|---|---:|---:|---:|---:|")
        rs = parts["generated"]
        gaps = []
        # Per cell and set, the summaries by agent: the checkpoint's greedy policy ("policy"),
        # the baseline ("pure_pursuit") and, where evaluated with a look-ahead, the policy as the
        # local planner of the baseline's A* path ("policy_guided").
        def summary(sc, agent, look=None):
            if look is not None and sc.get("guide_lookahead_m") != look:
                return None
            return next((a for a in sc.get("summaries", []) if a["agent"] == agent), None)
        for point, prs in by_point(rs).items():
            looks = sorted({r["scenarios"][k].get("guide_lookahead_m") for r in prs
                            for k in r["scenarios"] if r["scenarios"][k].get("guide_lookahead_m")})
            # One row per look-ahead: guided results of different look-aheads are not pooled.
            kinds = [("policy", None, point)] + [
                ("policy_guided", m, f"{point}, A* waypoints {m:g} m ahead") for m in looks]
            for agent, look, label in kinds:
                rates = {}
                for which in ["train", "held"]:
                    k = n = 0
                    spl, bk, bn, bspl = [], 0, 0, []
                    seeds = 0
                    for r in prs:
                        # `eval-SET` holds the policy, the baseline and the first look-ahead;
                        # `eval-SET@M` another look-ahead's guided runs (and the same policy
                        # and baseline again, not counted twice).
                        keys = [which] if look is None else [
                            k for k in r["scenarios"] if k.split("@")[0] == which]
                        a = next(filter(None, (summary(r["scenarios"][k], agent, look)
                                               for k in keys)), None)
                        if not a:
                            continue
                        sc = r["scenarios"].get(which) or r["scenarios"][keys[0]]
                        seeds += 1
                        k, n = k + round(a["success"]["rate"] * a["episodes"]), n + a["episodes"]
                        spl.append(a["spl"])
                        b = summary(sc, "pure_pursuit")
                        if b:
                            bk, bn = bk + round(b["success"]["rate"] * b["episodes"]), bn + b["episodes"]
                            bspl.append(b["spl"])
                    if n:
                        lo, hi = wilson(k, n)
                        rates[which] = k / n
                        b = f"{100 * bk / bn:.1f}%" if bn else "-"
                        w(f"| {label} ({seeds} seeds) | {which} | {100 * k / n:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}] ({k}/{n}) | {mean_ci(spl)} | {b} | {mean_ci(bspl)} |")
                if "train" in rates and "held" in rates:
                    gaps.append(f"{label} {100 * (rates['train'] - rates['held']):+.1f} points")
        w("")
        remeasured = [(name, a["measured_by_revision"]) for name, prs in by_point(rs).items()
                      for r in prs for sc in r["scenarios"].values()
                      for a in sc.get("summaries", [])
                      if a["agent"] == "pure_pursuit" and a.get("measured_by_revision")]
        if remeasured:
            names = sorted({n for n, _ in remeasured})
            revs = sorted({v for _, v in remeasured})
            w("The baseline's columns of " + ", ".join(f"`{n}`" for n in names) + " were re-measured")
            w("on the same tasks and seeds after a change to the baseline (`agents-report.py")
            w("rebaseline`, revision " + ", ".join(f"`{v[:7]}`" for v in revs) + "); the agent's are")
            w("from its training runs.")
            w("")
        if gaps:
            w("Generalisation gap (training-set success minus held-out success): "
              + "; ".join(gaps) + ".")
            w("")
    return "\n".join(L)


def rebaseline(ckpt):
    import subprocess
    import tempfile
    launcher = os.environ.get("LAUNCHER", os.path.join(ROOT, "target/release/launcher"))
    rev = subprocess.run(["git", "-C", ROOT, "rev-parse", "HEAD"], capture_output=True,
                         text=True, check=True).stdout.strip()
    with open(DATA) as f:
        rows = [json.loads(l) for l in f if l.strip()]
    for r in rows:
        for which, s in r.get("scenarios", {}).items():
            if r["part"] != "generated" or len(s.get("summaries", [])) < 2:
                continue
            with tempfile.TemporaryDirectory() as out:
                subprocess.run([launcher, "eval", "--checkpoint", ckpt, "--scenarios",
                                s["scenarios"], "--seed", str(s["seed"]), "--repeats",
                                str(s["repeats"]), "--out", out, "--no-trajectory"],
                               check=True, capture_output=True)
                new = load(glob.glob(os.path.join(out, "scenarios-*.json"))[0])
            b = [a for a in new["summaries"] if a["agent"] == "pure_pursuit"][0]
            b["measured_by_revision"] = rev
            s["summaries"] = [b if a["agent"] == "pure_pursuit" else a for a in s["summaries"]]
            print(f"rebaseline: {r['point']} seed {r['seed']} {which}: "
                  f"success {b['success']['rate']:.3f} spl {b['spl']:.3f}")
    with open(DATA + ".tmp", "w") as f:
        for r in rows:
            f.write(json.dumps(r, sort_keys=True) + "\n")
    os.replace(DATA + ".tmp", DATA)


def main():
    args = sys.argv[1:]
    if args[:1] == ["collect"]:
        collect(args[1])
        return
    if args[:1] == ["rebaseline"]:
        rebaseline(args[1])
        return
    check = "--check" in args
    with open(DATA) as f:
        rows = [json.loads(l) for l in f if l.strip()]
    write_or_check(REPORT, report(rows), check, "scripts/agents-report.py", ROOT)


if __name__ == "__main__":
    main()
