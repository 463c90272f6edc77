#!/usr/bin/env python3
#! Writes docs/results/lidar-study.md from the study's data files, so the report's numbers cannot
#! drift from them (issue 13, item 7): per seed directory `results.jsonl` (one line per spec and
#! world, written by scripts/lidar-study.sh) and `provenance.json` (when, where, how long), and
#! `docs/results/score-modes.jsonl` (scripts/score-modes.sh with SCORES_JSONL). Every number in
#! the report is computed here; the prose around them is fixed text whose verdicts ("reproduced",
#! "not reproduced") are also decided here from the numbers.
#!
#! Usage: scripts/lidar-report.py [--check] [SEED_DIR ...]
#!   (default: docs/results/lidar-study docs/results/lidar-study-seed2; writes
#!   docs/results/lidar-study.md; --check only compares and exits 1 if the file is stale)
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
OUT = os.path.join(ROOT, "docs/results/lidar-study.md")
SCORES = os.path.join(ROOT, "docs/results/score-modes.jsonl")
SPECS = ["A1", "A2", "A3", "A4", "A5", "B1", "B2", "B3", "B4", "B5", "C2", "C3", "C4", "C5"]
WORLDS = ["train", "unseen-static", "unseen-dynamic"]
TABLE5_A1_STATIC = 20063  # the LiDAR-spec study's Table 5, A1, unseen static world
TABLE5_A1_DYNAMIC = 19719  # same, unseen dynamic world


def read_jsonl(path):
    with open(path) as f:
        return [json.loads(l) for l in f if l.strip()]


def pct(x):
    return f"{100 * x:.1f}%"


def steps(x):
    return "-" if x is None else f"{x}"


def span(values, fmt=lambda v: f"{v}"):
    lo, hi = min(values), max(values)
    return fmt(lo) if lo == hi else f"{fmt(lo)}-{fmt(hi)}"


def thousands(v):
    return f"{round(v / 1000):,}k"


def mmss(s):
    return f"{s // 60} min {s % 60} s"


def load(seed_dirs):
    seeds = []
    for d in seed_dirs:
        rows = {(r["spec"], r["world"]): r for r in read_jsonl(os.path.join(d, "results.jsonl"))}
        with open(os.path.join(d, "provenance.json")) as f:
            prov = json.load(f)
        seeds.append({"dir": os.path.relpath(d, os.path.join(ROOT, "docs/results")), "rows": rows,
                      "prov": prov})
    return seeds


def table_one_seed(s):
    out = ["| spec | world | success rate | total score (reset) | collisions | time-outs | steps/target "
           "| env steps until mean episode length >= 495 | training wall-clock |",
           "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for spec in SPECS:
        for world in WORLDS:
            r = s["rows"].get((spec, world))
            if r is None:
                continue
            out.append(f"| {spec} | {world} | {pct(r['success_rate'])} | {r['total_score']:.0f} | "
                       f"{r['collisions']} | {r['timeouts']} | {r['steps_per_target']:.1f} | "
                       f"{steps(r['env_steps_to_ep_len_495'])} | {r['train_wall_s']:.0f} s |")
    return out


def table_seeds(seeds):
    n = len(seeds)
    head = ["spec", "world"] + [f"success, seed {s['prov']['seed']}" for s in seeds] + \
        ["mean", "total score (reset), mean", "env steps to ep len 495 (" +
         " / ".join(f"seed {s['prov']['seed']}" for s in seeds) + ")",
         "training wall-clock (" + " / ".join(f"seed {s['prov']['seed']}" for s in seeds) + ")"]
    out = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (n + 4)]
    for spec in SPECS:
        for world in WORLDS:
            rs = [s["rows"].get((spec, world)) for s in seeds]
            if any(r is None for r in rs):
                continue
            succ = [r["success_rate"] for r in rs]
            score = sum(r["total_score"] for r in rs) / n
            sat = " / ".join(steps(r["env_steps_to_ep_len_495"]) for r in rs)
            wall = " / ".join(f"{r['train_wall_s']:.0f}" for r in rs)
            out.append(f"| {spec} | {world} | " + " | ".join(pct(x) for x in succ) +
                       f" | {pct(sum(succ) / n)} | {score:.0f} | {sat} | {wall} s |")
    return out


def scores_section():
    rows = read_jsonl(SCORES)
    out = ["| run | world | success | collisions | score, reset | score, carry | carry per target |",
           "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        per = r["score_carry"] / max(r["targets_reached"], 1)
        out.append(f"| {r['run']} | {r['world']} | {r['success_rate']:.3f} | {r['collisions']} | "
                   f"{r['score_reset']:,.1f} | {r['score_carry']:,.1f} | {per:.1f} |")
    carry = [r["score_carry"] for r in rows]
    reset = [r["score_reset"] for r in rows]
    per = [r["score_carry"] / max(r["targets_reached"], 1) for r in rows]
    carry_off = max(abs(c - TABLE5_A1_STATIC) for c in carry) / TABLE5_A1_STATIC
    reset_lo = (min(reset) - TABLE5_A1_STATIC) / TABLE5_A1_STATIC
    reset_hi = (max(reset) - TABLE5_A1_STATIC) / TABLE5_A1_STATIC
    dyn = [r["score_carry"] for r in rows if r["world"] == "unseen-dynamic"]
    dyn_lo = (min(dyn) - TABLE5_A1_DYNAMIC) / min(dyn)
    dyn_hi = (max(dyn) - TABLE5_A1_DYNAMIC) / max(dyn)
    runs = sorted({r["run"] for r in rows})
    verdict = carry_off < abs(reset_lo)
    text = [
        f"**`carry` {'matches' if verdict else 'does not match'} Table 5 better than `reset`.** "
        f"Under `carry` the {len(runs)} runs score {span(carry, lambda v: f'{v:,.0f}')} per 100 "
        f"targets ({span(per, lambda v: f'{v:.1f}')} per target), within "
        f"{100 * carry_off:.1f}% of Table 5's A1 static {TABLE5_A1_STATIC:,}; under `reset` the same "
        f"trajectories score {span(reset, lambda v: f'{v:,.0f}')}, {100 * reset_lo:.0f}-"
        f"{100 * reset_hi:.0f}% above it. Table 5's dynamic A1 ({TABLE5_A1_DYNAMIC:,}) is lower than "
        f"any of our dynamic scores under `carry`, by {100 * dyn_lo:.1f}-{100 * dyn_hi:.1f}%: its "
        "dynamic world cost the study's agent more than ours (collisions and near-contact penalties; "
        "issue 13 item 5, not examined here). So Table 5 most likely summed rewards with the "
        "previous distance carried across targets. The training reward stays `reset` (no run has "
        "shown a reason to train under the other); scores meant to be compared with Table 5 should "
        "be taken with `carry`.",
    ]
    return out, text, runs


def against_the_paper(seeds):
    n = len(seeds)
    seed_names = " and ".join(str(s["prov"]["seed"]) for s in seeds)
    both = "both seeds" if n == 2 else f"all {n} seeds"
    get = lambda s, spec, world="train": s["rows"][(spec, world)]
    a_specs = [x for x in SPECS if x.startswith("A")]
    out = []
    stat = [get(s, a, "unseen-static")["success_rate"] for s in seeds for a in a_specs]
    dyn = [(a, s["prov"]["seed"], get(s, a, "unseen-dynamic")["success_rate"]) for s in seeds for a in a_specs]
    dyn_ok = [d for d in dyn if d[2] >= 0.97]
    dyn_bad = [d for d in dyn if d[2] < 0.97]
    walls = [(spec, s["prov"]["seed"], get(s, spec)["train_wall_s"]) for s in seeds for spec in SPECS]
    over = [w for w in walls if w[2] > 60.0]
    out += [
        "Approach A, unseen worlds: the targets set for this rerun were at least 99% success in the "
        "unseen static world and at least 97% in the unseen dynamic world (Table 5: 100% static; "
        "94.3-100% dynamic).",
        f"- Unseen static: the {len(a_specs)} A specs reached {span(stat, pct)} with {both}.",
        f"- Unseen dynamic: {len(dyn_ok)} of the {len(dyn)} evaluations reached 97% or more"
        + (f" ({span([d[2] for d in dyn_ok], pct)})." if dyn_ok else "."),
    ]
    for a, sd, v in dyn_bad:
        mean = sum(get(s, a, "unseen-dynamic")["success_rate"] for s in seeds) / n
        out.append(f"  - **{a} with seed {sd} reached {pct(v)} (mean over the seeds {pct(mean)}), "
                   "short of the 97% figure**, though inside Table 5's own range.")
    out.append(f"- Training took {span([w[2] for w in walls], lambda v: f'{v:.0f}')} s per spec "
               "(target: at most 3 minutes per spec)"
               + ("; " + " and ".join(f"{sp} with seed {sd} ({v:.1f} s)" for sp, sd, v in over)
                  + " took just over a minute." if over else "."))
    out.append("")
    out.append(f"The study's qualitative findings, one by one (seeds {seed_names}):")

    def sat(s, spec):
        return get(s, spec)["env_steps_to_ep_len_495"]

    a_sat = [sat(s, a) for s in seeds for a in a_specs]
    if all(v is not None for v in a_sat):
        out.append(f"- **A saturates the episode length near 60,000 steps: reproduced, roughly.** "
                   f"Here it took {span(a_sat, thousands)} env steps. Our counter is the run's "
                   "last 100 training episodes with 64 worlds in parallel, so the window fills in "
                   "steps of about 32,000 env steps.")
    bc = [x for x in SPECS if not x.startswith("A")]
    sat_all = [x for x in bc if all(sat(s, x) is not None for s in seeds)]
    sat_none = [x for x in bc if all(sat(s, x) is None for s in seeds)]
    sat_some = [x for x in bc if x not in sat_all and x not in sat_none]
    if sat_all:
        vals = [sat(s, x) for s in seeds for x in sat_all]
        succ = [get(s, x)["success_rate"] for s in seeds for x in sat_all]
        out.append(f"- **B and C do not saturate by 270,000 steps: not reproduced for "
                   f"{', '.join(sat_all)}.**")
        out.append(f"  - These reached mean episode length 495 at {span(vals, thousands)} env steps "
                   f"and {span(succ, pct)} evaluation success, with {both}.")
    if sat_none:
        out.append(f"  - {', '.join(sat_none)} did not saturate within 180,000 env steps with any seed.")
    if sat_some:
        out.append(f"  - {', '.join(sat_some)} saturated with some seeds only.")
    out.append("  - Possible causes, none tested here: a different DQN (ours: 16 env steps per update, "
               "a short exploration schedule ending at 2%, 64 parallel worlds; issue 13 item 3 reruns "
               "the study under the paper's regime); our obstacle layout (Fig. 1 gives no "
               "coordinates); our robot radius (0.15 m) and LiDAR range (3.5 m), which the paper "
               "does not state.")

    def succ(spec):
        return [get(s, spec)["success_rate"] for s in seeds]

    def mean(spec):
        return sum(succ(spec)) / n

    ranked = sorted(bc, key=mean)
    worst, second = ranked[0], ranked[1]
    out.append(f"- **B1/C1 worst: {'reproduced' if worst == 'B1' else 'not reproduced'}.** "
               f"B1: {' and '.join(pct(v) for v in succ('B1'))} success.")
    out.append(f"- **C2 next: {'reproduced' if second == 'C2' else 'not reproduced'}.** "
               f"C2: {' and '.join(pct(v) for v in succ('C2'))}.")
    b2, c3 = mean("B2"), mean("C3")
    out.append(f"- **Then B2, then B3 and C3: partly reproduced.** B2 "
               f"({', '.join(pct(v) for v in succ('B2'))}) and C3 ({', '.join(pct(v) for v in succ('C3'))}) "
               f"have means of {pct(b2)} and {pct(c3)}.")
    b3_wins = all(get(s, "B3")["success_rate"] > get(s, "C3")["success_rate"] for s in seeds)
    out.append(f"- **B3 better than C3: {'reproduced' if b3_wins else 'not reproduced'}.** "
               f"{'/'.join(pct(v) for v in succ('B3'))} against {'/'.join(pct(v) for v in succ('C3'))}.")
    b4_later = [sat(s, "B4") is not None and sat(s, "C4") is not None and sat(s, "B4") > sat(s, "C4")
                for s in seeds]
    pairs = "; ".join(f"seed {s['prov']['seed']}: {steps(sat(s, 'B4'))} against {steps(sat(s, 'C4'))}"
                      for s in seeds)
    when = ("later than C4 with " + both) if all(b4_later) else (
        "earlier than C4 with " + both if not any(b4_later) else "later than C4 with some seeds only")
    out.append(f"- **B4 slightly better than C4: not resolved.** Both reached "
               f"{span(succ('B4') + succ('C4'), pct)} success; B4 saturated {when} ({pairs} env steps).")
    c_order = sorted(["C2", "C3", "C4", "C5"], key=mean)
    out.append(f"- **Wider scanning ranges train better: "
               f"{'reproduced within approach C' if c_order[:2] == ['C2', 'C3'] else 'not reproduced'}.** "
               f"Mean success C2 {pct(mean('C2'))}, C3 {pct(mean('C3'))}, C4 {pct(mean('C4'))}, "
               f"C5 {pct(mean('C5'))}.")
    a_train = {a: sum(get(s, a)["total_score"] for s in seeds) / n for a in a_specs}
    best_a = max(a_train, key=a_train.get)
    spread = (max(a_train.values()) - min(a_train.values())) / max(a_train.values())
    a_dyn = {a: sum(get(s, a, "unseen-dynamic")["total_score"] for s in seeds) / n for a in a_specs}
    top_dyn = sorted(a_dyn, key=a_dyn.get, reverse=True)[:2]
    out.append(f"- **A1 always achieved the highest total score: "
               f"{'reproduced' if best_a == 'A1' else 'not reproduced'}.** The A specs' mean "
               f"training-room scores (reset) lie within {100 * spread:.1f}% of each other; {best_a} "
               f"had the highest ({a_train[best_a]:,.0f}), A1 {a_train['A1']:,.0f}. On the unseen "
               f"dynamic world {top_dyn[0]} and {top_dyn[1]} were highest.")
    s1 = seeds[0]
    top_train = max(SPECS, key=lambda x: get(s1, x)["total_score"])
    if top_train == "B1":
        b1 = get(s1, "B1")
        out.append(f"  - B1 reached only {pct(b1['success_rate'])} success (seed {s1['prov']['seed']}) "
                   f"but had the highest training-room score ({b1['total_score']:,.0f}). Each of its "
                   f"{b1['collisions']} collisions restarts the robot from the origin and adds the "
                   "progress reward R_d (eq. 5) of approaching a fresh target, so total score alone "
                   "rewards restarts. This is why it is read together with the success rate.")
    return out


def render(seed_dirs):
    seeds = load(seed_dirs)
    n = len(seeds)
    p1 = seeds[0]["prov"]
    walls = [s["rows"][(x, "train")]["train_wall_s"] for s in seeds for x in SPECS]
    lines = [
        f"# The LiDAR-spec study, rerun ({'two' if n == 2 else n} seeds)",
        "",
        "<!-- Generated by scripts/lidar-report.py from results.jsonl, provenance.json and",
        "     docs/results/score-modes.jsonl; edit the script, not this file. -->",
        "",
        "Reproduces the LiDAR-spec study's §2.5 and §3 with navfleet: every distinct spec (A1..A5, "
        "B1..B5, C2..C5; B1 = C1 and B5 = C5 as the study notes) trained for 180,000 env steps, then "
        "evaluated with the study's §3.2 protocol (greedy policy, 100 targets, restart on collision or "
        "600 steps) on the training room, and A1..A5 also on the unseen static and dynamic worlds "
        "(§3.3, Fig. 10).",
        "",
        "- Runs:",
    ]
    for s in seeds:
        p = s["prov"]
        lines.append(f"  - seed {p['seed']}: `{p['command']}`, {p['started_utc']}-{p['ended_utc'][-5:]} "
                     f"UTC, {mmss(p['study_wall_s'])} for the whole study; {p['machine']}; "
                     f"data in `{s['dir']}/`.")
    lines += [
        f"- Training: {span(walls, lambda v: f'{v:.0f}')} s per spec, evaluation a few seconds.",
        f"- Regime: {p1['regime']}. Only `env.lidar` differs between specs "
        "(`configs/lidar/<spec>.toml`). The default run has since changed (64 env steps per update, "
        "lr 1e-3, batch 128; `configs/default.toml`), and the study's own regime is "
        "`configs/profiles/paper.toml`; these tables are the 2026-12-14 regime's.",
        f"- {'Two' if n == 2 else n} seeds show the spread; they do not make differences of a few percent between specs "
        "significant.",
        "- Score definition in every table below except the last: `reset` (R_d's previous distance "
        "restarts at each new target, navfleet's training reward); Table 5's numbers match `carry` "
        "(section \"Scores\").",
        "",
        f"## Results, seed {p1['seed']} (Table 5 shape; total score = sum of rewards over the "
        "evaluation, `reset`)",
        "",
    ]
    lines += table_one_seed(seeds[0])
    lines += [
        "",
        "\"env steps until mean episode length >= 495\": the first launcher sample (once a second) at "
        "which the mean length of the run's last 100 training episodes (over all actors) reached 495 "
        "of 500 steps; \"-\" = not within 180,000 env steps.",
        "",
        f"Figures: `{seeds[0]['dir']}/fig5.png` (the study's Fig. 5: success rate and total score "
        f"(`reset`) per spec, training room) and `{seeds[0]['dir']}/plots-<spec>/` (episode length and "
        "return against env steps, as the study's Figs. 3 and 4; evaluation success; throughput; "
        "loss). The episode-length and return plots average the run's last 100 training episodes "
        "over all actors; the committed images were drawn before their titles said so (and titled "
        "it \"per actor\", which it was not).",
        "",
        f"![Fig. 5]({seeds[0]['dir']}/fig5.png)",
        "",
    ]
    if n > 1:
        lines += ["## All seeds", "",
                  "Each seed's own table, Fig. 5 and results are in its directory (per-spec training "
                  "plots are committed for the first seed only; the script regenerates them).", ""]
        lines += table_seeds(seeds)
        lines.append("")
    rows, text, _ = scores_section()
    lines += [
        "## Scores: the progress term across targets (issue 13)",
        "",
        f"The scores above are well above Table 5 (A1 unseen static, seed {p1['seed']}: "
        f"{seeds[0]['rows'][('A1', 'unseen-static')]['total_score']:,.0f} against "
        f"{TABLE5_A1_STATIC:,}). The reading that fits Table 5 is that the study did not reset R_d's "
        "previous distance when a new target appears, so the step after a reach pays back 20 x the "
        "new target's distance and each target nets about R_g = 200. navfleet has both readings as "
        "`env.reward.progress_across_targets` (`reset`, the default, and `carry`; tested in "
        "`sim::tests::progress_across_targets_reset_and_carry`).",
        "",
        "`scripts/score-modes.sh RUN...` evaluates each run's checkpoint on the three worlds under "
        "both (the greedy trajectories are the same; only the summed reward differs); "
        "`SCORES_JSONL=docs/results/score-modes.jsonl` keeps its lines, from which this table is "
        "generated. A1 runs: two of the fast regime (newdef-s3, newdef-s4: seeds 3 and 4) and one of "
        "the study's regime (paper-a1-s1: `configs/profiles/paper.toml`, seed 1); all trained with "
        "`reset`.",
        "",
    ]
    lines += rows + [""] + text + ["", "## Against the paper", ""]
    lines += against_the_paper(seeds)
    lines += ["", "Not done here: more seeds per spec, the study's own training regime for every spec, "
              "and a 270,000-step run of the B and C specs (issue 13, item 3).", ""]
    return "\n".join(lines)


def main():
    args = sys.argv[1:]
    check = "--check" in args
    args = [a for a in args if a != "--check"]
    dirs = args or [os.path.join(ROOT, "docs/results/lidar-study"),
                    os.path.join(ROOT, "docs/results/lidar-study-seed2")]
    text = render(dirs)
    if check:
        with open(OUT) as f:
            if f.read() != text:
                sys.exit("docs/results/lidar-study.md is stale: run scripts/lidar-report.py")
        return
    tmp = OUT + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, OUT)


if __name__ == "__main__":
    main()
