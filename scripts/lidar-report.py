#!/usr/bin/env python3
#! Writes docs/results/lidar-study.md from the study's data files, so the report's numbers cannot
#! drift from them: per seed directory `results.jsonl` (one line per spec and
#! world, written by scripts/lidar-study.sh) and `provenance.json` (when, where, how long), and
#! `docs/results/score-modes.jsonl` (scripts/score-modes.sh with SCORES_JSONL). Every number in
#! the report is computed here; the prose around them is fixed text whose verdicts ("reproduced",
#! "not reproduced") are also decided here from the numbers.
#!
#! It also writes docs/results/lidar-study-paper.md, the study under its own training regime
#! (the study's own regime and its dynamic world), from the paper-regime seed directories (results.jsonl with score
#! terms and the greedy criterion, provenance.json, curves.jsonl from scripts/lidar-curves.py),
#! side by side with the fast regime's seeds and Table 5.
#!
#! Usage: scripts/lidar-report.py [--check]
#!   (writes both reports; --check only compares and exits 1 if either file is stale)
import json
import os
import sys

from reportlib import write_or_check

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
OUT = os.path.join(ROOT, "docs/results/lidar-study.md")
OUT_PAPER = os.path.join(ROOT, "docs/results/lidar-study-paper.md")
FAST_DIRS = ["docs/results/lidar-study", "docs/results/lidar-study-seed2"]
PAPER_DIRS = ["docs/results/lidar-study-paper", "docs/results/lidar-study-paper-seed2",
              "docs/results/lidar-study-paper-seed3"]
# §3.1's longer horizon: the specs that did not saturate within 180,000 env steps, trained for
# 270,000 (exploration over 27,000), all seeds in one directory.
LONG_DIR = "docs/results/lidar-study-paper-270k"
# The fast regime's study rerun with the 2026-12-14 settings (configs/profiles/fast-2026-12-14.toml)
# to keep the learning curves its original runs did not: Fig. 3 for that regime, and a check that
# the regime reproduces its own saturation findings. All seeds in one directory.
FAST_CURVES_DIR = "docs/results/lidar-study-fast-curves"
# The geometry study: A1, B3 and C3 in the training room made harder one way at a time.
GEOMETRY_DIR = "docs/results/geometry-study"
GEOMETRIES = [("r025", "robot radius 0.25 m (0.15 m)"),
              ("gaps050", "the four closest obstacle pairs 0.5 m apart (0.90-0.94 m)"),
              ("clear005", "targets at least 0.05 m from obstacles (0.3 m)")]
# Table 5 of the LiDAR-spec study: (success %, total score) per A spec and unseen world.
TABLE5 = {
    "unseen-static": {"A1": (100, 20063), "A2": (100, 20035), "A3": (100, 19797),
                      "A4": (100, 19681), "A5": (100, 19769)},
    "unseen-dynamic": {"A1": (100, 19719), "A2": (97.1, 16449), "A3": (96.2, 15778),
                       "A4": (99.0, 17153), "A5": (94.3, 16859)},
}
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
    a, b = fmt(lo), fmt(hi)
    # "-623 to -249", not "-623--249", once signs are shown.
    sep = " to " if a[:1] in "+-" or b[:1] in "+-" else "-"
    return a if lo == hi else f"{a}{sep}{b}"


def n_seeds(n):
    return "1 seed" if n == 1 else f"{n} seeds"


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
        if prov.get("seeds", 1) != 1:
            sys.exit(f"{os.path.relpath(d, ROOT)}: one seed per directory expected, provenance says {prov['seeds']}")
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
        "not examined here). So Table 5 most likely summed rewards with the "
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
               "a short exploration schedule ending at 2%, 64 parallel worlds; `lidar-study-paper.md` "
               "reruns the study under the paper's regime); our obstacle layout (Fig. 1 gives no "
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
        "## Scores: the progress term across targets",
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
              "and a 270,000-step run of the B and C specs (the last two are in `lidar-study-paper.md`).", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# The study under its own regime (docs/results/lidar-study-paper.md)

SCORE_TERMS = os.path.join(ROOT, "docs/results/score-terms.jsonl")


def mean(xs):
    return sum(xs) / len(xs)


def mrange(xs, fmt):
    """'mean (min-max)' over the seeds, or the single value ('-' for none)."""
    if not xs:
        return "-"
    if len(xs) == 1 or min(xs) == max(xs):
        return fmt(xs[0]) if len(set(xs)) == 1 else fmt(mean(xs))
    return f"{fmt(mean(xs))} ({fmt(min(xs))}-{fmt(max(xs))})"


def sat_cell(vals, fmt=thousands):
    """Saturation over the seeds: mean (range) of those that saturated, and how many did."""
    hit = [v for v in vals if v is not None]
    if not hit:
        return "-"
    txt = mrange(hit, fmt)
    return txt if len(hit) == len(vals) else f"{txt} ({len(hit)}/{len(vals)} seeds)"


def load_paper(dirs):
    seeds = load(dirs)
    for s, d in zip(seeds, dirs):
        # scripts/lidar-curves.py writes curves.jsonl after the study; without it the report has
        # no seconds-from-launch for that seed (seconds_at gives None).
        path = os.path.join(d, "curves.jsonl")
        s["curves"] = {r["spec"]: r for r in read_jsonl(path)} if os.path.exists(path) else {}
        # Every spec and world must be there: a mean over a different set of seeds per spec would
        # be mislabelled by the tables' "N seeds".
        missing = [(x, w) for x in SPECS for w in (WORLDS if x.startswith("A") else ["train"])
                   if (x, w) not in s["rows"]]
        if missing:
            sys.exit(f"{os.path.relpath(d, ROOT)}: no results for " +
                     ", ".join(f"{x} {w}" for x, w in missing) + " (a cell failed or is still running)")
    return seeds


def seconds_at(curve, env_steps):
    """Seconds from launch of the first launcher sample at or after `env_steps` (None without)."""
    if curve is None or env_steps is None:
        return None
    for x, t in zip(curve["train"]["env_steps"], curve["train"]["time_s"]):
        if x >= env_steps:
            return t
    return None


def render_paper(paper_dirs, fast_dirs):
    P, F = load_paper(paper_dirs), load(fast_dirs)
    n, nf = len(P), len(F)
    a_specs = [x for x in SPECS if x.startswith("A")]
    bc = [x for x in SPECS if not x.startswith("A")]
    get = lambda s, spec, world="train": s["rows"].get((spec, world))
    col = lambda seeds, spec, key, world="train": [get(s, spec, world)[key] for s in seeds
                                                     if get(s, spec, world) is not None]
    p1 = P[0]["prov"]
    total_wall = sum(s["prov"]["study_wall_s"] for s in P)
    trainings = sum(1 for s in P for x in SPECS if get(s, x) is not None)
    walls = [get(s, x)["train_wall_s"] for s in P for x in SPECS if get(s, x) is not None]
    fast_walls = [get(s, x)["train_wall_s"] for s in F for x in SPECS]
    lines = [
        f"# The LiDAR-spec study under its own training regime ({n_seeds(n)})",
        "",
        "<!-- Generated by scripts/lidar-report.py from the seed directories' results.jsonl,",
        "     provenance.json and curves.jsonl; edit the script, not this file. -->",
        "",
        "The study of `lidar-study.md` rerun with the training regime the LiDAR-spec study itself used "
        "(§2.5, Table 3), so that differences between its findings and ours can be told apart from "
        "differences between the regimes. Every distinct spec trained for 180,000 env steps, then "
        "evaluated with §3.2's protocol (greedy, 100 targets, restart on collision or after 600 steps) "
        "on the training room and, for A1..A5, on the unseen static and dynamic worlds.",
        "",
        f"- Regime: {p1['regime']}.",
        f"- Fast regime for comparison: the {nf} seeds of `lidar-study.md` ({F[0]['prov']['regime']}).",
        "- Runs:",
    ]
    for s in P:
        p = s["prov"]
        lines.append(f"  - seed {p['seed']}: `{p['command']}`, {p['started_utc']}-{p['ended_utc'][-5:]} "
                     f"UTC, {mmss(p['study_wall_s'])}; {p['machine']}; data in `{s['dir']}/`."
                     + (f" {p['note']}" if p.get("note") else ""))
    lines += [
        "- Score definition in every table: `reset` (navfleet's training reward; `lidar-study.md`, "
        "section \"Scores\", shows that Table 5 matches `carry`).",
        "",
        "## Wall-clock",
        "",
        f"The whole study under the paper's regime ({trainings} trainings of 180,000 env steps, two at a "
        f"time, with their evaluations) took **{mmss(total_wall)}** "
        f"({' + '.join(mmss(s['prov']['study_wall_s']) for s in P)} for the seeds). One training took "
        f"{span(walls, lambda v: f'{v:.0f}')} s (mean {mean(walls):.0f} s), against "
        f"{span(fast_walls, lambda v: f'{v:.0f}')} s under the fast regime, where 64 worlds in two "
        "actors feed one update per 16 env steps; here one world feeds one update per 4 env steps, so "
        "the learner's update rate sets the pace. The study does not state its own training time; its "
        "Fig. 3 and Fig. 4 are drawn against env steps.",
        "",
    ]
    # A1 to saturation.
    a1 = []
    for s in P:
        r = get(s, "A1")
        st = r["env_steps_to_ep_len_495"]
        a1.append((s["prov"]["seed"], st, seconds_at(s["curves"].get("A1"), st),
                   r["env_steps_to_greedy_ep_len_495"]))
    fast_a1 = col(F, "A1", "env_steps_to_ep_len_495")
    lines += [
        "## A1: env steps and wall-clock to saturation",
        "",
        "| seed | env steps to mean episode length 495 | seconds from launch | same criterion, greedy episodes |",
        "|---:|---:|---:|---:|",
    ]
    for sd, st, t, g in a1:
        lines.append(f"| {sd} | {steps(st)} | {'-' if t is None else f'{t:.0f} s'} | {steps(g)} |")
    hit = [x for x in a1 if x[1] is not None]
    if hit:
        lines += [
            "",
            f"Under the paper's regime A1 saturated after {mrange([x[1] for x in hit], thousands)} env "
            f"steps, {mrange([x[2] for x in hit if x[2] is not None], lambda v: f'{v:.0f} s')} from "
            f"launch; under the fast regime after {mrange(fast_a1, thousands)} env steps (seeds "
            f"{', '.join(str(s['prov']['seed']) for s in F)}; the current default's times to solve "
            "are in `docs/benchmarks.md`, \"Time to solve\"). The study reports about 60,000.",
        ]
    lines += [""]
    # Training quality table.
    lines += [
        "## Training quality: steps to saturation",
        "",
        f"Mean (range) over the seeds that saturated; \"-\" = no seed within 180,000 env steps. "
        f"Training episodes are epsilon-greedy (the study's Fig. 3); \"greedy\" is the same criterion on "
        f"the 20 greedy episodes under the training rules that each periodic evaluation (every 10 s) "
        f"runs, the first evaluation at which they averaged 495 steps or more.",
        "",
        f"| spec | paper regime ({n_seeds(n)}) | paper regime, greedy | fast regime ({nf} seeds) |",
        "|---|---:|---:|---:|",
    ]
    for spec in SPECS:
        lines.append(f"| {spec} | {sat_cell(col(P, spec, 'env_steps_to_ep_len_495'))} | "
                     f"{sat_cell(col(P, spec, 'env_steps_to_greedy_ep_len_495'))} | "
                     f"{sat_cell(col(F, spec, 'env_steps_to_ep_len_495'))} |")
    # Path planning table.
    lines += [
        "",
        "## Path planning: evaluation after 180,000 env steps",
        "",
        f"Mean (range) over the seeds; collisions are per evaluation (100 targets). Table 5 gives "
        "the study's A specs in the unseen worlds.",
        "",
        "| spec | world | success, paper regime | collisions | total score (reset) | success, fast regime | collisions | Table 5 success | Table 5 score (carry) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for spec in SPECS:
        for world in WORLDS:
            ps = col(P, spec, "success_rate", world)
            if not ps:
                continue
            fs = col(F, spec, "success_rate", world)
            t5 = TABLE5.get(world, {}).get(spec)
            lines.append(
                f"| {spec} | {world} | {mrange(ps, pct)} | "
                f"{mrange(col(P, spec, 'collisions', world), lambda v: f'{v:.1f}'.rstrip('0').rstrip('.'))} | "
                f"{mrange(col(P, spec, 'total_score', world), lambda v: f'{v:,.0f}')} | "
                f"{mrange(fs, pct) if fs else '-'} | "
                f"{mrange(col(F, spec, 'collisions', world), lambda v: f'{v:.1f}'.rstrip('0').rstrip('.')) if fs else '-'} | "
                f"{'-' if t5 is None else f'{t5[0]}%'} | {'-' if t5 is None else f'{t5[1]:,}'} |")
    lines += [""]
    lines += paper_findings(P, F, get, col, a_specs, bc)
    lines += [""]
    lines += dynamic_section(P, F, get, col, a_specs)
    lines += long_horizon_section(P, get, col)
    lines += geometry_section(P, get)
    lines += fast_rerun_section(F, get, col)
    lines += [
        "",
        "## Figures",
        "",
        f"- `lidar-study-paper/fig3.svg`: the study's Fig. 3 (mean training episode length of the last "
        f"100 episodes against env steps, one panel per approach), with each evaluation's greedy "
        f"episode length as dots; first row the paper's regime (mean over "
        f"{'the ' + n_seeds(n) if n > 1 else 'one seed'})"
        + (", second row the fast regime (its rerun above, mean over its seeds)."
           if os.path.exists(os.path.join(ROOT, FAST_CURVES_DIR, "curves.jsonl")) else
           ". The fast regime's curves were not kept when its study ran (its per-spec plots are the "
           "PNGs in `lidar-study/plots-<spec>/`)."),
        f"- `lidar-study-paper/fig5.svg`: Fig. 5 (success rate and total score per spec, training room) "
        f"with both regimes side by side (means over each regime's seeds).",
        f"- `lidar-study-paper/plots-<spec>/`: the first seed's training plots per spec.",
        "",
        "![Fig. 3, both regimes](lidar-study-paper/fig3.svg)"
        if os.path.exists(os.path.join(ROOT, FAST_CURVES_DIR, "curves.jsonl")) else
        "![Fig. 3, paper regime](lidar-study-paper/fig3.svg)",
        "",
        "![Fig. 5, both regimes](lidar-study-paper/fig5.svg)",
        "",
    ]
    return "\n".join(lines)


def versus(a, b):
    """'a better than b' over the seeds: decided only when the seeds' ranges do not overlap."""
    if not a or not b:
        return "not measured"
    if min(a) > max(b):
        return "reproduced"
    if max(a) < min(b):
        return "not reproduced"
    return "not resolved"


def paper_findings(P, F, get, col, a_specs, bc):
    out = ["## The study's findings under its own regime", ""]
    a_sat = [v for x in a_specs for v in col(P, x, "env_steps_to_ep_len_495")]
    a_hit = [v for v in a_sat if v is not None]
    a_ok = len(a_hit) == len(a_sat) and 40_000 <= mean(a_hit) <= 90_000
    out.append(f"- **A saturates the episode length after about 60,000 env steps: "
               f"{'reproduced' if a_ok else 'not reproduced'}.** {len(a_hit)} of {len(a_sat)} A trainings "
               f"saturated, after {mrange(a_hit, thousands) if a_hit else '-'} env steps.")
    all_sat = [x for x in bc if all(v is not None for v in col(P, x, "env_steps_to_ep_len_495"))]
    none_sat = [x for x in bc if all(v is None for v in col(P, x, "env_steps_to_ep_len_495"))]
    some_sat = [x for x in bc if x not in all_sat and x not in none_sat]
    fast_all = [x for x in bc if all(v is not None for v in col(F, x, "env_steps_to_ep_len_495"))]
    if not all_sat and not some_sat:
        verdict = "reproduced within 180,000 env steps"
    else:
        verdict = (f"not reproduced for {', '.join(all_sat + some_sat)}"
                   + (f" ({', '.join(some_sat)} with some seeds only)" if some_sat else "")
                   + (f"; holds for {', '.join(none_sat)} within 180,000 env steps" if none_sat else ""))
    out.append(f"- **B and C do not saturate (the study: not even by 270,000 env steps): {verdict}.**")
    if all_sat:
        vals = [v for x in all_sat for v in col(P, x, "env_steps_to_ep_len_495")]
        out.append(f"  - {', '.join(all_sat)} saturated with every seed, after {mrange(vals, thousands)} env steps.")
    if some_sat:
        for x in some_sat:
            v = col(P, x, "env_steps_to_ep_len_495")
            out.append(f"  - {x} saturated with {sum(y is not None for y in v)} of {len(v)} seeds.")
    if none_sat:
        out.append(f"  - {', '.join(none_sat)} did not saturate with any seed within 180,000 env steps"
                   + (" (section \"270,000 env steps\" below for the longer horizon)."
                      if os.path.exists(os.path.join(ROOT, LONG_DIR, "results.jsonl")) else "."))
    out.append(f"  - Under the fast regime {len(fast_all)} of the {len(bc)} B and C specs saturated with every "
               f"seed ({', '.join(fast_all) if fast_all else 'none'}).")
    # Greedy against epsilon-greedy.
    pairs = [(e, g) for x in SPECS for e, g in zip(col(P, x, "env_steps_to_ep_len_495"),
                                                   col(P, x, "env_steps_to_greedy_ep_len_495"))]
    both = [(e, g) for e, g in pairs if e is not None and g is not None]
    greedy_only = [1 for e, g in pairs if e is None and g is not None]
    if both:
        a_g = [g for x in a_specs for g in col(P, x, "env_steps_to_greedy_ep_len_495") if g is not None]
        nearer = ("the epsilon-greedy training episodes" if abs(mean(a_hit or [0]) - 60_000) <=
                  abs(mean(a_g or [0]) - 60_000) else "greedy episodes")
        out += [
            f"- **The criterion on greedy episodes.** Where both were reached ({len(both)} trainings), "
            f"greedy episodes averaged 495 steps {mrange([e - g for e, g in both], thousands)} env steps "
            f"before the epsilon-greedy training episodes did"
            + (f"; in {len(greedy_only)} more trainings only the greedy episodes got there." if greedy_only else ".")
            + f" For A the greedy criterion was met after {mrange(a_g, thousands) if a_g else '-'} env steps.",
            f"  - **Which one the study's Fig. 3 shows:** most likely {nearer}. Its value for A "
            "(about 60,000) is nearer to that criterion here, and Stable-Baselines3, which the study "
            "trained with, logs `rollout/ep_len_mean` from its Monitor wrapper over the last 100 "
            "training episodes, which are acted epsilon-greedily (epsilon 0.05 at the end of SB3's "
            "schedule). An epsilon of 0.05 alone ends some episodes early: a random action next to an "
            "obstacle can be a collision.",
        ]

    def msucc(seeds, spec):
        return mean(col(seeds, spec, "success_rate"))

    def su(seeds, spec):
        return col(seeds, spec, "success_rate")

    ranked = sorted(bc, key=lambda x: msucc(P, x))
    out.append(f"- **Ranking in the training room (mean success, paper regime):** "
               + ", ".join(f"{x} {pct(msucc(P, x))}" for x in ranked) + ". A finding is called "
               "reproduced or not only where the seeds' ranges do not overlap, otherwise not resolved.")

    def worst(seeds):
        others = [v for x in bc if x != "B1" for v in su(seeds, x)]
        return versus(others, su(seeds, "B1"))

    def c2_next(seeds):
        rest = [v for x in bc if x not in ("B1", "C2") for v in su(seeds, x)]
        return versus(rest, su(seeds, "C2"))

    def c_chain(seeds):
        v = [versus(su(seeds, b), su(seeds, a)) for a, b in (("C2", "C3"), ("C3", "C4"))]
        c5 = "reproduced" if msucc(seeds, "C5") >= msucc(seeds, "C4") else versus(su(seeds, "C5"), su(seeds, "C4"))
        v.append(c5)
        return ("reproduced" if all(x == "reproduced" for x in v) else
                "not reproduced" if any(x == "not reproduced" for x in v) else
                "not resolved")

    checks = [
        ("B1/C1 worst", worst),
        ("C2 next", c2_next),
        ("B3 better than C3", lambda S: versus(su(S, "B3"), su(S, "C3"))),
        ("B4 slightly better than C4", lambda S: versus(su(S, "B4"), su(S, "C4"))),
        ("wider scanning ranges train better within C (C2 < C3 < C4 <= C5)", c_chain),
    ]
    for name, f in checks:
        out.append(f"  - {name}: {f(P)} (fast regime: {f(F)}).")
    a_train = {x: col(P, x, "total_score") for x in a_specs}
    best = max(a_train, key=lambda x: mean(a_train[x]))
    a1 = a_train["A1"]
    a1_verdict = ("reproduced" if all(min(a1) > max(a_train[x]) for x in a_specs if x != "A1") else
                  "not reproduced" if any(min(a_train[x]) > max(a1) for x in a_specs if x != "A1") else
                  "not resolved (the seeds' ranges overlap)")
    out.append(f"- **A1 has the highest total score: {a1_verdict}.** "
               f"Mean training-room scores (reset): "
               + ", ".join(f"{x} {mean(a_train[x]):,.0f}" for x in a_specs)
               + f"; the highest mean is {best}'s, and the five lie within "
               f"{100 * (max(mean(v) for v in a_train.values()) / min(mean(v) for v in a_train.values()) - 1):.1f}% of each other.")
    return out


def long_horizon_section(P, get, col):
    """§3.1's 270,000 env steps for the specs that did not saturate within 180,000."""
    if not os.path.exists(os.path.join(ROOT, LONG_DIR, "results.jsonl")):
        return []
    rows = read_jsonl(os.path.join(ROOT, LONG_DIR, "results.jsonl"))
    with open(os.path.join(ROOT, LONG_DIR, "provenance.json")) as f:
        prov = json.load(f)
    # One entry per seed, shaped as load()'s, so the helpers above apply.
    L = [{"rows": {(r["spec"], r["world"]): r for r in rows if r["seed"] == sd}, "prov": prov}
         for sd in sorted({r["seed"] for r in rows})]
    specs = [x for x in SPECS if any(get(s, x) is not None for s in L)]
    # Which specs qualified: none of their 180,000-step seeds saturated (the seeds known when the
    # 270,000-step runs started are named in their provenance note; all seeds now).
    long_seeds_started = prov.get("based_on_seeds", [1, 2])
    now_none = {x for x in SPECS if not x.startswith("A")
                and all(v is None for v in col(P, x, "env_steps_to_ep_len_495"))}
    # The comparisons at 180,000 use the same seeds as the 270,000-step runs.
    L_seeds = {r["seed"] for r in rows}
    P = [s for s in P if s["prov"]["seed"] in L_seeds]
    out = [
        "",
        f"## 270,000 env steps (§3.1), {n_seeds(len(L))}",
        "",
        "The study discusses whether B and C saturate by 270,000 env steps. "
        + ", ".join(specs) + " trained again for 270,000 env steps under the same regime "
        "(exploration over the first 10%, now 27,000 env steps), then were evaluated in the training "
        "room: the specs that had not saturated with any seed within 180,000 env steps when these "
        f"runs were started (seeds {', '.join(str(sd) for sd in sorted(long_seeds_started))})"
        + (f"; {', '.join(now_none - set(specs))} did not saturate with the later seeds either and "
           "was not rerun" if now_none - set(specs) else "")
        + (f"; {', '.join(set(specs) - now_none)} saturated with a later seed" if set(specs) - now_none else "")
        + ".",
        "",
    ]
    out += [
        f"- {'Seed' if len(L) == 1 else 'Seeds'} {', '.join(str(sd) for sd in sorted({r['seed'] for r in rows}))}: `{prov['command']}`, "
        f"{prov['started_utc']}-{prov['ended_utc'][-5:]} UTC, {mmss(prov['study_wall_s'])}; {prov['machine']}; "
        f"data in `{LONG_DIR.split('/', 2)[2]}/`." + (f" {prov['note']}" if prov.get("note") else ""),
        "",
        "| spec | saturated within 270,000 | env steps to saturation | greedy criterion | success at 270,000 | collisions | success at 180,000, same seeds | training wall-clock |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    one = lambda v: f"{v:.1f}".rstrip("0").rstrip(".")
    late = []
    for x in specs:
        sat = col(L, x, "env_steps_to_ep_len_495")
        hit = [v for v in sat if v is not None]
        if any(v > 180_000 for v in hit):
            late.append(x)
        out.append(f"| {x} | {len(hit)} of {len(sat)} | {sat_cell(sat)} | "
                   f"{sat_cell(col(L, x, 'env_steps_to_greedy_ep_len_495'))} | "
                   f"{mrange(col(L, x, 'success_rate'), pct)} | {mrange(col(L, x, 'collisions'), one)} | "
                   f"{mrange(col(P, x, 'success_rate'), pct)} | "
                   f"{mrange(col(L, x, 'train_wall_s'), lambda v: f'{v:.0f} s')} |")
    never = [x for x in specs if all(v is None for v in col(L, x, "env_steps_to_ep_len_495"))]
    some = [x for x in specs if x not in never]
    out += [""]
    if never:
        out.append(f"- {', '.join(never)} did not saturate with any seed within 270,000 env steps: the "
                   "study's statement holds for "
                   + ("them" if len(never) > 1 else "it") + " under its own regime.")
    if some:
        out.append(f"- {', '.join(some)} saturated with at least one seed within 270,000 env steps"
                   + (f" ({', '.join(late)} only after 180,000)" if late else "") + ".")
    gain = [mean(col(L, x, "success_rate")) - mean(col(P, x, "success_rate")) for x in specs]
    out.append(f"- Greedy success in the training room changed by {span([100 * g for g in gain], lambda v: f'{v:+.1f}')} "
               f"percentage points against the 180,000-step runs of the same seeds ({n_seeds(len(P))}; means).")
    return out


def fast_rerun_section(F, get, col):
    """The fast regime rerun for its curves, against the original fast-regime runs."""
    if not os.path.exists(os.path.join(ROOT, FAST_CURVES_DIR, "curves.jsonl")):
        return []
    rows = read_jsonl(os.path.join(ROOT, FAST_CURVES_DIR, "results.jsonl"))
    with open(os.path.join(ROOT, FAST_CURVES_DIR, "provenance.json")) as f:
        prov = json.load(f)
    R = [{"rows": {(r["spec"], r["world"]): r for r in rows if r["seed"] == sd}, "prov": prov}
         for sd in sorted({r["seed"] for r in rows})]
    missing = [x for x in SPECS if any(get(s, x) is None for s in R)]
    if missing:
        sys.exit(f"{FAST_CURVES_DIR}: no training-room results for {', '.join(missing)} with every seed")
    one = lambda v: f"{v:.1f}".rstrip("0").rstrip(".")
    out = [
        "",
        f"## The fast regime rerun for its learning curves ({n_seeds(len(R))})",
        "",
        "The fast regime's study (`lidar-study.md`) kept no learning curves, so its Fig. 3 could not "
        "be drawn. It ran again with that day's settings, now `configs/profiles/fast-2026-12-14.toml` "
        "(the default run has changed since), plus 20 greedy episodes per evaluation for the greedy "
        "criterion. Its curves are Fig. 3's second row below; the tables above keep the original "
        "runs' numbers. Here the rerun stands against the original, spec by spec, as a check that "
        "the regime reproduces its own findings.",
        "",
        f"- {'Seed' if len(R) == 1 else 'Seeds'} {', '.join(str(sd) for sd in sorted({r['seed'] for r in rows}))}: "
        f"`{prov['command']}`, {prov['started_utc']}-{prov['ended_utc'][-5:]} UTC, "
        f"{mmss(prov['study_wall_s'])}; {prov['machine']}; data in `{FAST_CURVES_DIR.split('/', 2)[2]}/`."
        + (f" {prov['note']}" if prov.get("note") else ""),
        "",
        f"| spec | saturation, original ({n_seeds(len(F))}) | saturation, rerun | rerun, greedy criterion | "
        "success, original | success, rerun | collisions, rerun |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for x in SPECS:
        out.append(f"| {x} | {sat_cell(col(F, x, 'env_steps_to_ep_len_495'))} | "
                   f"{sat_cell(col(R, x, 'env_steps_to_ep_len_495'))} | "
                   f"{sat_cell(col(R, x, 'env_steps_to_greedy_ep_len_495'))} | "
                   f"{mrange(col(F, x, 'success_rate'), pct)} | {mrange(col(R, x, 'success_rate'), pct)} | "
                   f"{mrange(col(R, x, 'collisions'), one)} |")

    def every(seeds):
        return {x for x in SPECS if all(v is not None for v in col(seeds, x, "env_steps_to_ep_len_495"))}

    def none_(seeds):
        return {x for x in SPECS if all(v is None for v in col(seeds, x, "env_steps_to_ep_len_495"))}

    order = lambda xs: ", ".join(x for x in SPECS if x in xs) or "none"
    same_every, same_none = every(F) == every(R), none_(F) == none_(R)
    out += [""]
    if same_every and same_none:
        out.append(f"- The rerun saturated the same specs with every seed ({order(every(R))}) and "
                   f"left the same ones unsaturated with every seed ({order(none_(R))}).")
    else:
        out.append(f"- Saturated with every seed: original {order(every(F))}; rerun {order(every(R))}.")
        out.append(f"- Saturated with no seed: original {order(none_(F))}; rerun {order(none_(R))}.")
    both = [(mean([v for v in col(F, x, "env_steps_to_ep_len_495")]),
             mean([v for v in col(R, x, "env_steps_to_ep_len_495")]))
            for x in every(F) & every(R)]
    if both:
        out.append("- Where both saturated with every seed, the rerun's mean env steps to saturation "
                   f"differ from the original's by {span([r - o for o, r in both], lambda v: f'{v / 1000:+.0f}k')} "
                   f"({len(both)} specs).")
    gsat = [(x, col(R, x, "env_steps_to_ep_len_495"), col(R, x, "env_steps_to_greedy_ep_len_495"))
            for x in SPECS]
    lead = [e - g for _, es, gs in gsat for e, g in zip(es, gs) if e is not None and g is not None]
    greedy_only = sum(1 for _, es, gs in gsat for e, g in zip(es, gs) if e is None and g is not None)
    if lead:
        out.append(f"- Greedy episodes met the criterion {mrange(lead, thousands)} env steps before the "
                   "epsilon-greedy (0.02) training episodes where both did"
                   + (f"; in {greedy_only} more training{'s' if greedy_only > 1 else ''} only the "
                      "greedy episodes did." if greedy_only else "."))
    return out


def geometry_section(P, get):
    """The geometry study: A1, B3, C3 under harder settings of the geometry the study leaves unstated."""
    path = os.path.join(ROOT, GEOMETRY_DIR, "results.jsonl")
    if not os.path.exists(path):
        return []
    rows = read_jsonl(path)
    with open(os.path.join(ROOT, GEOMETRY_DIR, "provenance.json")) as f:
        prov = json.load(f)
    spec_of = lambda r: os.path.splitext(os.path.basename(r["spec"]))[0]
    by = {}
    for r in rows:
        by.setdefault((spec_of(r), r["geometry"]), []).append(r)
    specs = [x for x in SPECS if any(k[0] == x for k in by)]
    seeds = sorted({r["seed"] for r in rows})
    base = [s for s in P if s["prov"]["seed"] in seeds]
    one = lambda v: f"{v:.1f}".rstrip("0").rstrip(".")
    out = [
        "",
        "## The geometry the study does not state",
        "",
        "The study gives no robot radius, minimum obstacle gap or target clearance. A1, B3 and C3 "
        "trained under the paper's regime for 180,000 env steps in the training room made harder one "
        f"way at a time ({'; '.join(f'`{g}`: {d}' for g, d in GEOMETRIES)}; navfleet's values in "
        "brackets), then were evaluated in that room. \"unchanged\" is the same seed's cell of the "
        "study above.",
        "",
        f"- Command: `{prov['command']}`, {prov['started_utc']}-{prov['ended_utc'][-5:]} UTC, "
        f"{mmss(prov['study_wall_s'])}; {prov['machine']}; {'seed' if len(seeds) == 1 else 'seeds'} {', '.join(map(str, seeds))}; data in "
        f"`{GEOMETRY_DIR.split('/', 2)[2]}/`.",
        "",
        "| spec | geometry | success | collisions | time-outs | total score (reset) | env steps to saturation | greedy criterion |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    succ = {}
    for x in specs:
        b = [get(s, x) for s in base if get(s, x) is not None]
        if b:
            succ[(x, "unchanged")] = mean([r["success_rate"] for r in b])
            out.append(f"| {x} | unchanged | {mrange([r['success_rate'] for r in b], pct)} | "
                       f"{mrange([r['collisions'] for r in b], one)} | {mrange([r['timeouts'] for r in b], one)} | "
                       f"{mrange([r['total_score'] for r in b], lambda v: f'{v:,.0f}')} | "
                       f"{sat_cell([r['env_steps_to_ep_len_495'] for r in b])} | "
                       f"{sat_cell([r['env_steps_to_greedy_ep_len_495'] for r in b])} |")
        for g, _ in GEOMETRIES:
            rs = by.get((x, g))
            if not rs:
                continue
            succ[(x, g)] = mean([r["success_rate"] for r in rs])
            out.append(f"| {x} | {g} | {mrange([r['success_rate'] for r in rs], pct)} | "
                       f"{mrange([r['collisions'] for r in rs], one)} | {mrange([r['timeouts'] for r in rs], one)} | "
                       f"{mrange([r['total_score'] for r in rs], lambda v: f'{v:,.0f}')} | "
                       f"{sat_cell([r['env_steps_to_ep_len_495'] for r in rs])} | "
                       f"{sat_cell([r['env_steps_to_greedy_ep_len_495'] for r in rs])} |")
    out += [""]
    unchanged_ahead = succ.get(("B3", "unchanged"), 0) > succ.get(("C3", "unchanged"), 1)
    for g, desc in [("unchanged", "the unchanged room")] + GEOMETRIES:
        if ("B3", g) not in succ or ("C3", g) not in succ:
            continue
        b3, c3 = succ[("B3", g)], succ[("C3", g)]
        a1 = succ.get(("A1", g))
        sat_a1 = ([get(s, "A1")["env_steps_to_ep_len_495"] for s in base if get(s, "A1")] if g == "unchanged"
                  else [r["env_steps_to_ep_len_495"] for r in by.get(("A1", g), [])])
        sat_bc = ([get(s, x)["env_steps_to_ep_len_495"] for x in ("B3", "C3") for s in base if get(s, x)]
                  if g == "unchanged" else
                  [r["env_steps_to_ep_len_495"] for x in ("B3", "C3") for r in by.get((x, g), [])])
        out.append(
            f"- `{g}`: B3 {pct(b3)} against C3 {pct(c3)}, so B3 is "
            f"{('better than' if g == 'unchanged' or not unchanged_ahead else 'still better than') if b3 > c3 else 'no better than'} C3"
            + ("" if a1 is None else f"; A1 {pct(a1)}")
            + f"; A1 saturated in {sum(v is not None for v in sat_a1)} of {len(sat_a1)} trainings"
            + f", B3 and C3 in {sum(v is not None for v in sat_bc)} of {len(sat_bc)}.")
    kept = all(succ[("B3", g)] > succ[("C3", g)] for g, _ in [("unchanged", "")] + GEOMETRIES
               if ("B3", g) in succ and ("C3", g) in succ)
    # Saturation against the unchanged room, per spec (epsilon-greedy criterion, Fig. 3's).
    def sat_of(x, g):
        if g == "unchanged":
            return [get(s, x)["env_steps_to_ep_len_495"] for s in base if get(s, x)]
        return [r["env_steps_to_ep_len_495"] for r in by.get((x, g), [])]
    lost = [(x, g) for x in specs for g, _ in GEOMETRIES
            if by.get((x, g)) and any(v is not None for v in sat_of(x, "unchanged"))
            and all(v is None for v in sat_of(x, g))]
    won = [(x, g) for x in specs for g, _ in GEOMETRIES
           if by.get((x, g)) and sat_of(x, "unchanged") and all(v is None for v in sat_of(x, "unchanged"))
           and any(v is not None for v in sat_of(x, g))]
    drop = {g: [succ[(x, "unchanged")] - succ[(x, g)] for x in specs if (x, g) in succ and (x, "unchanged") in succ]
            for g, _ in GEOMETRIES}
    margins = [100 * (succ[("B3", g)] - succ[("C3", g)]) for g, _ in [("unchanged", "")] + GEOMETRIES
               if ("B3", g) in succ and ("C3", g) in succ]
    c3_spread = [get(s, "C3")["success_rate"] for s in P if get(s, "C3") is not None]
    out += ["", f"**B3 {'was ahead of' if kept else 'was not always ahead of'} C3 under every setting with "
            f"seed {', '.join(map(str, seeds))}** (margins {span(margins, lambda v: f'{v:.1f}')} points). "
            "One seed per setting, so this is an indication, not a ranking: C3's own success in the "
            f"unchanged room spans {span([100 * v for v in c3_spread], lambda v: f'{v:.1f}')}% over the "
            f"study's {n_seeds(len(c3_spread))}."]
    sat_txt = ("**Saturation changes:** " + "; ".join(
        f"{x} no longer saturates with `{g}`" for x, g in lost) + "".join(
        f"; {x} saturates with `{g}` but not in the unchanged room" for x, g in won) + "."
        if lost or won else "**Saturation does not change** under any setting.")
    out += ["", sat_txt + " Success changes by "
            + "; ".join(f"{span([-100 * v for v in drop[g]], lambda v: f'{v:+.1f}')} points with `{g}`"
                        for g, _ in GEOMETRIES if drop[g])
            + " (A1, B3, C3; the harder room's success minus the unchanged one's)."]
    return out


def terms_mean(seeds, col, spec, world):
    ts = [t for t in col(seeds, spec, "score_terms", world) if t]
    if not ts:
        return None
    return {k: mean([t[k] for t in ts]) for k in ("progress", "goal", "obstacle", "collision")}


def dynamic_section(P, F, get, col, a_specs):
    rows, drops = [], {}
    for x in a_specs:
        t5s, t5d = TABLE5["unseen-static"][x], TABLE5["unseen-dynamic"][x]
        failed = 100 / (t5d[0] / 100) - 100
        dp = mean(col(P, x, "total_score", "unseen-static")) - mean(col(P, x, "total_score", "unseen-dynamic"))
        df = mean(col(F, x, "total_score", "unseen-static")) - mean(col(F, x, "total_score", "unseen-dynamic"))
        drops[x] = (t5s[1] - t5d[1], dp, df)
        rows.append(f"| {x} | {t5s[1] - t5d[1]:,} | {failed:.1f} | {dp:,.0f} | "
                   f"{mrange(col(P, x, 'collisions', 'unseen-dynamic'), lambda v: f'{v:.1f}'.rstrip('0').rstrip('.'))} | "
                   f"{df:,.0f} | {mrange(col(F, x, 'collisions', 'unseen-dynamic'), lambda v: f'{v:.1f}'.rstrip('0').rstrip('.'))} |")
    bigger = [x for x in a_specs if drops[x][0] > drops[x][1]]
    smaller = [x for x in a_specs if x not in bigger]
    intro = ("Table 5's scores drop from the unseen static to the unseen dynamic world by more than "
             "ours do under the paper's regime for " + (", ".join(bigger) if bigger else "no A spec")
             + (f" (not for {', '.join(smaller)})" if smaller and bigger else "") + ".")
    out = [
        "## The dynamic world",
        "",
        f"{intro} Drop = static score - dynamic score (mean over the seeds; the study's under its own "
        "score definition, ours under `reset`), and the dynamic world's collisions per evaluation:",
        "",
        "| spec | Table 5 drop | Table 5 failed attempts | drop, paper regime | collisions, paper regime | drop, fast regime | collisions, fast regime |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ] + rows
    tm = {(x, w): terms_mean(P, col, x, w) for x in a_specs for w in ("unseen-static", "unseen-dynamic")}
    dps = [tm[(x, "unseen-dynamic")]["progress"] - tm[(x, "unseen-static")]["progress"] for x in a_specs
           if tm[(x, "unseen-dynamic")] and tm[(x, "unseen-static")]]
    progress_txt = ("less progress (detours around movers, and attempts cut short)" if all(v < 0 for v in dps)
                    else f"progress, which changes by {span(dps, lambda v: f'{v:+,.0f}')} (mean over the seeds; "
                         "detours and cut-short attempts pay less, extra attempts pay more)")
    out += [
        "",
        "Where our scores come from: each evaluation's total split into the reward's terms "
        "(`score_terms` of the evaluation files, new: progress R_d, goal R_g, obstacle -sum R_o; the "
        "paper's reward has no collision term), paper regime, mean over the seeds:",
        "",
        "| spec | world | progress | goal | obstacle | total |",
        "|---|---|---:|---:|---:|---:|",
    ]
    deltas = []
    for x in a_specs:
        ts = {w: terms_mean(P, col, x, w) for w in ("unseen-static", "unseen-dynamic")}
        if any(v is None for v in ts.values()):
            continue
        for w, t in ts.items():
            out.append(f"| {x} | {w} | {t['progress']:,.0f} | {t['goal']:,.0f} | {t['obstacle']:,.0f} | "
                       f"{sum(t.values()):,.0f} |")
        deltas.append({k: ts["unseen-dynamic"][k] - ts["unseen-static"][k] for k in ts["unseen-static"]})
    if deltas:
        dp = [d["progress"] for d in deltas]
        do = [d["obstacle"] for d in deltas]
        dg = [d["goal"] for d in deltas]
        out += [
            "",
            f"Dynamic minus static over A1..A5: progress {span(dp, lambda v: f'{v:+,.0f}')}, obstacle "
            f"{span(do, lambda v: f'{v:+,.0f}')}, goal {span(dg, lambda v: f'{v:+,.0f}')}"
            + (" (every evaluation reached its 100 targets)." if all(v == 0 for v in dg) else "."),
        ]
    out += [
        "",
        "**Why the drops are small here.** The reward has no collision term: a collision only ends an "
        "attempt. The progress that attempt made stays paid (20 x the distance it covered toward its "
        "target), the restart from the origin draws a new target, and the 100 reached targets still "
        "pay 100 x R_g. What the dynamic world changes here is therefore the two other terms: "
        f"{progress_txt} and more obstacle "
        "penalty. The obstacle term is a difference of potentials (eq. 7) along each reading, so it "
        "telescopes: approaching an obstacle costs what moving away refunds, and only readings that "
        "leave the 2 m zone (no refund) or end an attempt near an obstacle cost anything net. Movers "
        "passing the robot therefore cost little, and a collision's own reading costs at most "
        f"1/2 (1/r - 1/2)^2 = {0.5 * (1 / 0.15 - 0.5) ** 2:.0f} at our robot radius r = 0.15 m.",
        "",
        "**What the study's drop would need.** "
        + per_failure_text(P, col, a_specs),
    ]
    out += score_terms_section()
    return out


def per_failure_text(P, col, a_specs):
    """The points per failed attempt Table 5's drop implies, against what ours cost."""
    need = []
    for x in a_specs:
        t5s, t5d = TABLE5["unseen-static"][x], TABLE5["unseen-dynamic"][x]
        failed = 100 / (t5d[0] / 100) - 100
        if failed > 0.5:
            need.append((x, (t5s[1] - t5d[1]) / failed))
    ours = []
    for x in a_specs:
        c = mean(col(P, x, "collisions", "unseen-dynamic"))
        if c > 0:
            d = mean(col(P, x, "total_score", "unseen-static")) - mean(col(P, x, "total_score", "unseen-dynamic"))
            ours.append((x, d / c))
    text = (f"Table 5's dynamic {', '.join(x for x, _ in need)} lost "
            f"{span([v for _, v in need], lambda v: f'{v:,.0f}')} points per failed attempt (drop / "
            "failed attempts implied by its success rate). Here, under the paper's regime, the "
            "dynamic world cost "
            + (span([v for _, v in ours], lambda v: f"{v:+,.0f}") if ours else "nothing")
            + " points per collision (drop / collisions, `reset`). Under eq. (4)-(7) as written no "
            "term of a failed attempt can cost several hundred points: R_g is never negative, R_d of "
            "an attempt is at most 20 x the world's diameter, and the obstacle term telescopes.")
    rows = read_jsonl(SCORE_TERMS) if os.path.exists(SCORE_TERMS) else []
    by = {}
    for r in rows:
        by.setdefault((r["run"], r["readings"]), {})[r["world"]] = r["total_score"]
    drop = lambda rd: [w["unseen-static"] - w["unseen-dynamic"] for (run, k), w in by.items()
                       if k == rd and "unseen-static" in w and "unseen-dynamic" in w]
    obs, allr = drop("observed"), drop("all_rays")
    if obs and allr:
        text += (f" Summing the obstacle term over all 23 rays instead of the observed readings (a "
                 "reading that does not telescope when rays sweep across obstacle edges) changes the "
                 f"drop from {span(obs, lambda v: f'{v:,.0f}')} to {span(allr, lambda v: f'{v:,.0f}')} "
                 "(section below), so it does not explain it either, and it puts the static score far "
                 "below Table 5's.")
    text += (" Neither regime reproduces the drop, so it is not a matter of training; what in the "
             "study's evaluation made a dynamic failure this expensive (a penalty while in contact, "
             "steps spent pushed by a mover) is not described there and stays open.")
    return text


def score_terms_section():
    rows = read_jsonl(SCORE_TERMS) if os.path.exists(SCORE_TERMS) else []
    if not rows:
        return []
    out = ["", "### Score terms under other readings", "",
           "`scripts/score-terms.sh RUN...` re-evaluates trained checkpoints (greedy, so the trajectories "
           "are the same) with the obstacle sum over the observed readings (`observed`, the default) "
           "and over all 23 cast rays (`all_rays`), under `carry`; lines in "
           "`docs/results/score-terms.jsonl`.", "",
           "| run | world | readings | collisions | progress | goal | obstacle | total (carry) |",
           "|---|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        t = r["score_terms"]
        out.append(f"| {r['run']} | {r['world']} | {r['readings']} | {r['collisions']} | "
                   f"{t['progress']:,.0f} | {t['goal']:,.0f} | {t['obstacle']:,.0f} | {r['total_score']:,.0f} |")
    by = {}
    for r in rows:
        by.setdefault((r["run"], r["readings"]), {})[r["world"]] = r["total_score"]
    drops = [(run, rd, w["unseen-static"] - w["unseen-dynamic"]) for (run, rd), w in sorted(by.items())
             if "unseen-static" in w and "unseen-dynamic" in w]
    if drops:
        t5 = ", ".join(f"{x} {TABLE5['unseen-static'][x][1] - TABLE5['unseen-dynamic'][x][1]:,}"
                       for x in ["A1", "A2", "A3", "A4", "A5"])
        out += ["", "Drop (static - dynamic) under `carry`: " +
                "; ".join(f"{run} with `{rd}` {d:,.0f}" for run, rd, d in drops) +
                f". Table 5: {t5}."]
    return out


def main():
    check = "--check" in sys.argv[1:]
    outputs = [(OUT, render([os.path.join(ROOT, d) for d in FAST_DIRS]))]
    paper = [os.path.join(ROOT, d) for d in PAPER_DIRS
             if os.path.exists(os.path.join(ROOT, d, "results.jsonl"))]
    if paper:
        outputs.append((OUT_PAPER, render_paper(paper, [os.path.join(ROOT, d) for d in FAST_DIRS])))
    for path, text in outputs:
        write_or_check(path, text, check, "scripts/lidar-report.py", ROOT)


if __name__ == "__main__":
    main()
