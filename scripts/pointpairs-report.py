#!/usr/bin/env python3
#! Writes docs/results/pointpairs-a2c.md, the report of the point-pairs paper's A2C experiment, from
#! its data files, so the report's numbers cannot drift from them. Results
#! directories (written by scripts/pointpairs-a2c.sh): docs/results/pointpairs-a2c/ (the four
#! default runs), pointpairs-a2c-long/ (the 900 s repeat of fleet-code-advantage) and
#! pointpairs-a2c-strict/ (strict lock-step, 3 seeds). Per run directory: result.json, summary.json,
#! config.toml and, for runs made since the script writes it, curves.json; per results directory:
#! provenance.json (when, where, which command), table.md (checked against result.json) and
#! sweep.json where present (its evaluation options are checked).
#!
#! Every number in the report is computed here from those files, or is a named constant below
#! (the paper's own figures, code constants of navfleet). The prose around the numbers is fixed
#! text; the words that depend on numbers ("a collision policy", "never", "half of") are
#! decided here, and a sentence the data no longer support stops the script with exit status 1
#! and a message naming it. Where a number needs a training curve (periodic evaluations, entropy
#! over time, when the return levelled off), it comes from the run's curves.json; runs without one
#! get a qualitative sentence that points at the figure showing the curve.
#! Numbers are formatted with Python's own rounding (as the tables are), "about N" with two
#! significant figures.
#!
#! Python's standard library only (tomllib from 3.11; older Pythons read the configs with a small
#! reader of the subset they use).
#!
#! Usage: scripts/pointpairs-report.py [--check]
#!   (writes the report; --check only compares and exits 1 if the file is stale)
import json
import math
import os
import re
import sys
import textwrap
from datetime import datetime

from reportlib import write_or_check

try:
    import tomllib  # Python 3.11+
except ImportError:  # older Pythons: the small reader below
    tomllib = None

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
RESULTS = os.path.join(ROOT, "docs/results")
OUT = os.path.join(RESULTS, "pointpairs-a2c.md")
MAIN, LONG, STRICT = "pointpairs-a2c", "pointpairs-a2c-long", "pointpairs-a2c-strict"
# Run names in the order scripts/pointpairs-a2c.sh tables them.
ALL_RUNS = ["paper-loop", "fleet", "fleet-sparse", "fleet-code-advantage", "paper-loop-strict",
            "paper-loop-author-strict"]
DEFAULT_RUNS = ALL_RUNS[:4]
WORLD_FILE = "configs/worlds/random_000.toml"
AUTHOR_WORLD_FILE = "configs/worlds/pointpairs_author.toml"

# The point-pairs paper (§2-3) and its published code.
PAPER_EPISODES = 1000
PAPER_HOURS = 2
PAPER_CPU = "i7-8750H"
PAPER_LR = 1e-4
PAPER_CODE_LR = 1e-3  # the default of the paper's code
PAPER_GAMMA = 0.999
PAPER_SPEED = 2.0  # m/s, up/down/left/right
PAPER_ACTIONS = 4
PAPER_REACH_REWARD = 10.0
PAPER_REACH_DISTANCE = 0.4
PAPER_COLLISION_REWARD = -10.0
PAPER_K = -0.1
# The evaluation (launcher eval, the LiDAR-spec study's §3.2, as scripts/pointpairs-a2c.sh runs it).
EVAL_TARGETS = 100
EVAL_MAX_ATTEMPTS = 2000
EVAL_MAX_STEPS = 600
# navfleet code constants the prose quotes.
WARM_UP_S = 3  # launcher/src/supervise/mod.rs WARM_UP_S: samples left out of the mean rates
# learner/src/process/mod.rs publish_pace: A2C's pacing slack is
# 4 x max(num_envs, batch_len) x min(max_actors, 8) env steps.
SLACK_FACTOR, SLACK_MAX_ACTORS = 4, 8
# Probes made while investigating; their data were not kept.
PROBE_AUTHOR_S = 90
PROBE_S = 60
PROBE_ENTROPY_COEF = 0.1

# Thresholds behind the verdict words.
COLLISION_SUCCESS = 0.05  # a collision policy: greedy success below this ...
COLLISION_SHARE = 0.95  # ... and at least this share of attempts ending in a collision
LEFT_SUCCESS = 0.10  # a periodic evaluation at or above this has left the collision policy
LOW_ENTROPY = 0.2  # nats: "nearly deterministic" below this
LEVEL_SHARE = 0.1  # returns "levelled off" once every later 10 s mean is this close to the end
# (as a share of the whole rise)
HALF = (0.45, 0.55)  # a share written as "half"


class Stale(Exception):
    """The data no longer support a fixed sentence of the report."""


def need(ok, what):
    if not ok:
        raise Stale(what)


# ---------------------------------------------------------------------------------------------
# Formatting


def f0(v):
    return f"{v:.0f}"


def f1(v):
    return f"{v:.1f}"


def g(v):
    return f"{v:g}"


def sci(v):
    """1e-05 -> 1e-5."""
    m, e = f"{v:.0e}".split("e")
    return f"{m}e{int(e)}"


def about(v):
    """Two significant figures, with thousands separators: 1094.8 -> 1,100."""
    return f"{float(f'{v:.2g}'):,.0f}" if abs(v) >= 10 else f"{float(f'{v:.2g}'):g}"


def kilo(v):
    return f"{v / 1000:.0f}k"


def about_kilo(v):
    return f"{float(f'{v:.2g}') / 1000:g}k"


def mega(v):
    return f"{v / 1e6:.3g} M"


def pct(x, nd=1):
    return f"{100 * x:.{nd}f}%"


def pct_auto(x):
    """32% above 10%, 1.1% below."""
    return pct(x, 0 if x >= 0.1 else 1)


def span(values, fmt):
    """'lo-hi' of the formatted values, or the one value; negative values run from the one nearest
    zero ('-19 to -33', the separator once signs are shown)."""
    vals = sorted(values, reverse=all(v < 0 for v in values))
    lo, hi = fmt(vals[0]), fmt(vals[-1])
    if lo == hi:
        return lo
    sep = " to " if lo[:1] in "+-" or hi[:1] in "+-" else "-"
    return f"{lo}{sep}{hi}"


def pct_span(values, nd=1):
    """'1.1-2.2%' (one % sign)."""
    s = span(values, lambda v: f"{100 * v:.{nd}f}")
    return s + "%"


NUMBER_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven",
                8: "eight", 9: "nine", 10: "ten"}


def word(n, capital=False):
    w = NUMBER_WORDS.get(n, str(n))
    return w.capitalize() if capital else w


def times_word(n):
    return {1: "once", 2: "twice"}.get(n, f"{word(n)} times")


def minutes(s):
    return f"{s / 60:g}"


def minutes_word(m):
    """'5' -> 'Five' (a sentence's first word)."""
    return word(int(m), True) if m.isdigit() else m


def hhmm(iso):
    return parse_utc(iso).strftime("%H:%M")


def date(iso):
    return parse_utc(iso).strftime("%Y-%m-%d")


def parse_utc(iso):
    for f in ("%Y-%m-%dT%H:%M:%SZ", "%Y-%m-%dT%H:%MZ"):
        try:
            return datetime.strptime(iso, f)
        except ValueError:
            pass
    raise ValueError(f"not a UTC time: {iso}")


# ---------------------------------------------------------------------------------------------
# Loading


def read_toml(path):
    with open(path, "rb") as f:
        data = f.read()
    return tomllib.loads(data.decode()) if tomllib else mini_toml(data.decode(), path)


def mini_toml(text, path):
    """The TOML of resolved config.toml files and the world files, for Pythons without tomllib:
    [table] and [[array of tables]] headers, bare keys, and values that are strings without
    escapes, numbers, booleans, arrays and inline tables on one line. Anything else is an error."""
    root = {}
    cur = root

    def table(keys, array):
        t = root
        for k in keys[:-1]:
            t = t.setdefault(k, {})
            t = t[-1] if isinstance(t, list) else t
        if array:
            t.setdefault(keys[-1], []).append({})
            return t[keys[-1]][-1]
        return t.setdefault(keys[-1], {})

    def value(s, i):
        s_i = s[i]
        if s_i == '"':
            j = s.index('"', i + 1)
            need("\\" not in s[i:j], f"{path}: no escapes in strings")
            return s[i + 1:j], j + 1
        if s_i in "[{":
            close, out = ("]", []) if s_i == "[" else ("}", {})
            i += 1
            while True:
                while s[i] in " ,":
                    i += 1
                if s[i] == close:
                    return out, i + 1
                if close == "]":
                    v, i = value(s, i)
                    out.append(v)
                else:
                    k, rest = s[i:].split("=", 1)
                    j = len(s) - len(rest)
                    while s[j] == " ":
                        j += 1
                    out[k.strip()], i = value(s, j)
        j = i
        while j < len(s) and s[j] not in ",]} ":
            j += 1
        word = s[i:j]
        if word in ("true", "false"):
            return word == "true", j
        try:
            return (float(word) if any(c in word for c in ".eE") or word in ("inf", "nan")
                    else int(word)), j
        except ValueError:
            raise Stale(f"{path}: cannot read the value {word!r} without tomllib")

    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            array = line.startswith("[[")
            cur = table(line.strip("[]").split("."), array)
            continue
        key, rest = line.split("=", 1)
        try:
            v, i = value(rest.strip(), 0)
        except (IndexError, ValueError):
            raise Stale(f"{path}:{n}: a value on more than one line, which needs tomllib")
        tail = rest.strip()[i:].strip()
        need(not tail or tail.startswith("#"), f"{path}:{n}: one value per line")
        cur[key.strip()] = v
    return root


def read_json(path):
    with open(path) as f:
        return json.load(f)


def load_dir(name):
    """One results directory: its runs (in table order), provenance, sweep.json and table.md."""
    d = os.path.join(RESULTS, name)
    runs = []
    for n in ALL_RUNS:
        subs = [n] + sorted(x for x in os.listdir(d) if x.startswith(f"{n}-seed"))
        for sub in subs:
            p = os.path.join(d, sub)
            if not os.path.exists(os.path.join(p, "result.json")):
                continue
            config = read_toml(os.path.join(p, "config.toml"))
            curves = os.path.join(p, "curves.json")
            runs.append({
                "name": n, "dir": sub, "path": f"{name}/{sub}",
                "result": read_json(os.path.join(p, "result.json")),
                "summary": read_json(os.path.join(p, "summary.json")),
                "config": config,
                "curves": read_json(curves) if os.path.exists(curves) else None,
            })
    sweep = os.path.join(d, "sweep.json")
    with open(os.path.join(d, "table.md")) as f:
        table = f.read()
    return {"name": name, "runs": runs, "prov": read_json(os.path.join(d, "provenance.json")),
            "sweep": read_json(sweep) if os.path.exists(sweep) else None, "table": table}


def run(data, name, dir_name=None):
    rs = [r for r in data["runs"] if r["dir"] == (dir_name or name)]
    need(rs, f"{data['name']}/{dir_name or name}/result.json exists")
    return rs[0]


def seeds_of(data, name):
    return [r for r in data["runs"] if r["name"] == name]


def cfg(r, path, default=None):
    v = r["config"]
    for k in path.split("."):
        if not isinstance(v, dict) or k not in v:
            return default
        v = v[k]
    return v


def seed(r):
    return r["result"].get("seed", cfg(r, "run.seed"))


def session_of(data, run_dir):
    for s in data["prov"]["sessions"]:
        if run_dir in s["runs"]:
            return s
    raise Stale(f"{data['name']}/provenance.json names the session of {run_dir}")


def window(data, dirs):
    """(start, end) UTC of the runs: their training times where recorded, else their sessions'."""
    sessions = [session_of(data, d) for d in dirs]
    if all(d in s.get("trained", {}) for d, s in zip(dirs, sessions)):
        t = [s["trained"][d] for d, s in zip(dirs, sessions)]
        return min(x["started_utc"] for x in t), max(x["ended_utc"] for x in t)
    return min(s["started_utc"] for s in sessions), max(s["ended_utc"] for s in sessions)


def machine(m):
    note = f"{m['cpu_note']}, " if m.get("cpu_note") else ""
    return (f"{m['arch']}, {m['cpus']} {m['cpu_kind']} ({note}\"{m['cpu_model']}\"), "
            f"{m['memory_gib']} GiB, {m['gpu']}")


# ---------------------------------------------------------------------------------------------
# Checks of the data against each other


TABLE_COLUMNS = {
    # header of scripts/pointpairs-a2c.sh's table.md -> the cell it writes from result.json
    "run": lambda r: r["run"],
    "seed": lambda r: f"{r.get('seed', '-')}",
    "wall-clock": lambda r: f"{r['train_wall_s']:.0f} s",
    "episodes": lambda r: f"{r['episodes']}",
    "env steps": lambda r: f"{r['env_steps']}",
    "updates": lambda r: f"{r['updates']}",
    "return, episodes 1-100": lambda r: opt(r["return_first_100"]),
    "return, 901-1000": lambda r: opt(r["return_901_1000"]),
    "return, last 1000": lambda r: opt(r["return_last_1000"]),
    "final entropy": lambda r: f"{r['entropy_final']:.3f}",
    "policy lag, mean of the last window / max": lambda r: (
        f"{opt(r.get('policy_lag_mean_final'))} / {opt(r.get('policy_lag_max'), '%.0f')}"),
    "segments dropped": lambda r: opt(r.get("segments_dropped"), "%.0f"),
    "eval success": lambda r: (f"{100 * r['eval_success_rate']:.1f}% "
                               f"({r['eval_targets']}/{r['eval_attempts']})"),
    "eval collisions / time-outs": lambda r: f"{r['eval_collisions']} / {r['eval_timeouts']}",
    "steps per target": lambda r: f"{r['eval_steps_per_target']:.1f}",
}


def opt(v, p="%.1f"):
    return "-" if v is None else p % v


def table(runs, columns, label=lambda r: r["result"]["run"]):
    out = ["| " + " | ".join(columns) + " |",
           "|---|" + "---:|" * (len(columns) - 1)]
    for r in runs:
        cells = [label(r) if c == "run" else TABLE_COLUMNS[c](r["result"]) for c in columns]
        out.append("| " + " | ".join(cells) + " |")
    return out


def check_table_md(data):
    """table.md (the sweep script's own copy) must be the table of the directory's result.json."""
    lines = data["table"].strip().splitlines()
    columns = [c.strip() for c in lines[0].strip("|").split("|")]
    need(all(c in TABLE_COLUMNS for c in columns), f"{data['name']}/table.md has known columns")
    need(table(data["runs"], columns) == lines,
         f"{data['name']}/table.md is the table of its result.json files")


def check_eval(data):
    """Every evaluation ran with the protocol the report states."""
    s = data["sweep"]
    if s is not None:
        o = s["eval_options"]
        need((o["targets"], o["max_attempts"], o["max_steps_per_target"]) ==
             (EVAL_TARGETS, EVAL_MAX_ATTEMPTS, EVAL_MAX_STEPS),
             f"{data['name']}/sweep.json: evaluation {EVAL_TARGETS} targets, "
             f"{EVAL_MAX_ATTEMPTS} attempts, {EVAL_MAX_STEPS} steps")
    for r in data["runs"]:
        x = r["result"]
        need(x["eval_targets"] == EVAL_TARGETS or x["eval_attempts"] == EVAL_MAX_ATTEMPTS,
             f"{r['path']}: the evaluation stopped at {EVAL_TARGETS} targets or "
             f"{EVAL_MAX_ATTEMPTS} attempts")
        need(x["eval_targets"] + x["eval_collisions"] + x["eval_timeouts"] <= x["eval_attempts"],
             f"{r['path']}: evaluation counts add up")


def check_sessions(data):
    """A session's time window must hold its runs' training wall-clock (times to the minute)."""
    for s in data["prov"]["sessions"]:
        walls = [run(data, None, d)["result"]["train_wall_s"] for d in s["runs"]]
        length = (parse_utc(s["ended_utc"]) - parse_utc(s["started_utc"])).total_seconds()
        need(length + 60 >= sum(walls),
             f"{data['name']}/provenance.json: {s['started_utc']}-{s['ended_utc']} holds its runs' "
             f"{sum(walls):.0f} s of training")
        if "duration_min_about" in s:
            need(s["duration_min_about"] * 60 + 60 >= sum(walls),
                 f"{data['name']}/provenance.json: about {s['duration_min_about']} minutes holds "
                 f"its runs' {sum(walls):.0f} s of training")


def session_minutes(s):
    return s["wall_s"] / 60 if "wall_s" in s else s["duration_min_about"]


def check_paper_settings(r):
    """The settings the report calls "same" as the paper's."""
    checks = [
        ("learner.a2c.lr", PAPER_LR), ("learner.a2c.gamma", PAPER_GAMMA),
        ("env.robot.model.kind", "holonomic"), ("env.robot.model.speed", PAPER_SPEED),
        ("env.observation.goal", "robot_minus_goal"), ("env.reward.kind", "paper000"),
        ("env.reward.reach_reward", PAPER_REACH_REWARD),
        ("env.episode.reach_distance", PAPER_REACH_DISTANCE),
        ("env.reward.collision_reward", PAPER_COLLISION_REWARD),
        ("env.lidar.output", "points"), ("env.episode.on_reach", "end"),
        ("learner.network.encoder", "local_notion"),
    ]
    for key, want in checks:
        need(cfg(r, key) == want, f"{r['path']}/config.toml: {key} = {want!r} (the paper's)")


# ---------------------------------------------------------------------------------------------
# Derived quantities


def collision_policy(x):
    """Greedy success below COLLISION_SUCCESS, most attempts ending in a collision."""
    return (x["eval_success_rate"] < COLLISION_SUCCESS and
            x["eval_collisions"] / x["eval_attempts"] >= COLLISION_SHARE)


def collision_share(x):
    return x["eval_collisions"] / x["eval_attempts"]


def timeout_share(x):
    return x["eval_timeouts"] / x["eval_attempts"]


# The tables of a world file that describe the world (the reward and observation tables are left
# out: fleet-sparse changes the reward in the same world).
WORLD_TABLES = ("world", "robot", "lidar", "episode")
_worlds = {}


def subset(want, have):
    """Every key of want has the same value in have (tables compared key by key)."""
    if isinstance(want, dict):
        return isinstance(have, dict) and all(k in have and subset(v, have[k])
                                              for k, v in want.items())
    if isinstance(want, list):
        return (isinstance(have, list) and len(want) == len(have) and
                all(subset(a, b) for a, b in zip(want, have)))
    return want == have


def in_world(r, world_file):
    """The run's resolved config.toml has every world, robot, LiDAR and episode setting of
    world_file."""
    if world_file not in _worlds:
        _worlds[world_file] = read_toml(os.path.join(ROOT, world_file))
    w = _worlds[world_file]
    return all(subset(w.get(t, {}), cfg(r, f"env.{t}", {})) for t in WORLD_TABLES)


def mean_pair_distance(w, h):
    """Mean distance between two uniform points in a w x w square."""
    need(w == h, "the arena is square (the typical distance below assumes it)")
    return w * (2 + math.sqrt(2) + 5 * math.log(1 + math.sqrt(2))) / 15


def geometry(r):
    """The numbers of the reward argument, from the run's world."""
    w = cfg(r, "env.world.boundary.width")
    h = cfg(r, "env.world.boundary.height")
    k = cfg(r, "env.reward.distance_gain")
    step = cfg(r, "env.robot.model.speed") * cfg(r, "env.robot.action_dt")
    typical = round(mean_pair_distance(w, h))  # the prose uses whole metres
    shapes = cfg(r, "env.world.random_obstacles.shapes")
    need(len(shapes) == 1 and shapes[0]["kind"] == "circle", "one circular obstacle shape")
    width = 2 * (shapes[0]["radius"] + cfg(r, "env.robot.radius"))
    count = cfg(r, "env.world.random_obstacles.count")
    density = count * width / (w * h)
    return {
        "w": w, "h": h, "k": k, "step": step, "typical": typical,
        "step_cost": abs(k) * typical, "mean_cost": abs(k) * typical / 2,
        "reach_cost": typical / step * abs(k) * typical / 2,
        "count": count, "width": width, "density": density,
        # Chance that a straight run of the typical length crosses an obstacle (Poisson).
        "p_cross": 1 - math.exp(-density * typical),
    }


def evals(r):
    c = r["curves"]
    if not c or not c["evals"]["time_s"]:
        return None
    e = c["evals"]
    return list(zip(e["time_s"], e["env_steps"], e["success_rate"]))


def excursions(ev):
    """Maximal runs of consecutive periodic evaluations at or above LEFT_SUCCESS."""
    out, cur = [], []
    for x in ev:
        if x[2] >= LEFT_SUCCESS:
            cur.append(x)
        elif cur:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def bins_10s(r):
    """Training returns in 10 s bins of learner time: (start_s, mean return, last episode)."""
    c = r["curves"]
    if not c or not c["returns_per_s"]["time_s"]:
        return None
    p = c["returns_per_s"]
    out = {}
    for t, n, ep, ret in zip(p["time_s"], p["count"], p["episodes"], p["return_mean"]):
        out.setdefault(int(t // 10) * 10, []).append((n, ret, ep))
    return [(t, sum(n * r for n, r, _ in b) / sum(n for n, _, _ in b), max(e for _, _, e in b))
            for t, b in sorted(out.items())]


def level_off(r):
    """(seconds, episodes, level) from which every 10 s mean of the training return stays within
    LEVEL_SHARE of the whole rise (first 10 s to the level, the mean of the last 30 s) of the
    level; None without curves."""
    b = bins_10s(r)
    if not b or len(b) < 6:
        return None
    level = sum(x[1] for x in b[-3:]) / 3
    tolerance = LEVEL_SHARE * abs(level - b[0][1])
    i = len(b)
    while i > 0 and abs(b[i - 1][1] - level) <= tolerance:
        i -= 1
    t, _, ep = b[min(i, len(b) - 1)]
    return t, ep, level


def entropy_low_after(r):
    """Seconds until the entropy was first below LOW_ENTROPY, from curves.json (None without)."""
    c = r["curves"]
    if not c:
        return None
    e = c["entropy"]
    return next((t for t, v in zip(e["time_s"], e["entropy"]) if v < LOW_ENTROPY), None)


# ---------------------------------------------------------------------------------------------
# Sections


def intro(D):
    r = run(D[MAIN], "paper-loop")
    need(cfg(r, "learner.a2c.lr") == PAPER_LR and cfg(r, "learner.a2c.gamma") == PAPER_GAMMA,
         "paper-loop trains with the paper's lr and gamma")
    return [
        "# The point-pairs paper's experiment, rerun: Local Notion A2C on LiDAR point pairs",
        "",
        "<!-- Generated by scripts/pointpairs-report.py from the result.json, summary.json, config.toml,",
        "     curves.json and provenance.json files of docs/results/pointpairs-a2c*/; edit the script,",
        "     not this file. -->",
        "",
        "The point-pairs paper (§2-3, Fig. 2) trains an A2C agent with its \"Local Notion\" pair-wise "
        "network",
        f"on Cartesian LiDAR points, in randomly generated worlds, with lr {sci(PAPER_LR)} and gamma "
        f"{g(PAPER_GAMMA)}, for {PAPER_EPISODES}",
        f"episodes (about {PAPER_HOURS} hours on an {PAPER_CPU}). It shows the accumulated reward of "
        "each episode (Fig. 2b)",
        "and reports \"an explicit convergence to obtain high rewards\".",
        "",
    ]


def code_advantage_summary(short, long_):
    """The two bullets on the terminal-step advantage of the paper's code."""
    xs, xl = short["result"], long_["result"]
    s_min = minutes(cfg(short, "run.max_seconds"))
    l_min = minutes(cfg(long_, "run.max_seconds"))
    need(xs["eval_success_rate"] >= LEFT_SUCCESS,
         f"the {s_min}-minute code-advantage run left the collision policy "
         f"(final greedy success >= {pct(LEFT_SUCCESS, 0)})")
    need(xl["eval_success_rate"] < COLLISION_SUCCESS,
         f"the {l_min}-minute code-advantage run ends below {pct(COLLISION_SUCCESS, 0)} greedy "
         "success")
    ev = evals(short)
    if ev:
        exc = excursions(ev)
        need(exc, f"the {s_min}-minute run's periodic success reached {pct(LEFT_SUCCESS, 0)}")
        t_leave = exc[0][0][0]
        pre = [x[2] for x in ev if x[0] < t_leave]
        need(pre, f"the {s_min}-minute run started at the collision policy")
        peak = max(ev, key=lambda x: x[2])
        after = [x for x in ev if x[0] > peak[0]]
        low = min(after, key=lambda x: x[2]) if after else None
        unstable = low is not None and low[2] < LEFT_SUCCESS
        trail = f" -> {pct_auto(low[2])}" if low else ""
        first = (f"  - a {s_min}-minute run held the collision policy for about "
                 f"{t_leave / 60:.0f} minutes, then left it{' unstably' if unstable else ''}",
                 f"    (periodic greedy success {pct_auto(max(pre))} -> {pct_auto(peak[2])}{trail}, "
                 f"and {pct_auto(xs['eval_success_rate'])} at the end);")
    else:
        last = short["summary"]["last_counters"]["eval_success"]
        unstable = last < LEFT_SUCCESS
        first = (f"  - a {s_min}-minute run held the collision policy for most of the run, then left "
                 f"it{' unstably' if unstable else ''}",
                 f"    (`fleet-code-advantage/eval_success.png`; the last periodic greedy evaluation "
                 f"gave {pct_auto(last)},",
                 f"    the final checkpoint {pct_auto(xs['eval_success_rate'])});")
    # How the long run ended: "the collision policy" only when collision_policy() holds.
    if collision_policy(xl):
        end = (f"ended at the collision policy ({pct_auto(xl['eval_success_rate'])} greedy "
               f"success, {pct(collision_share(xl), 0)} of attempts ending in a collision)")
    else:
        end = (f"ended at {pct_auto(xl['eval_success_rate'])} greedy success, with "
               f"{pct(timeout_share(xl), 0)} of attempts timing out and "
               f"{pct(collision_share(xl), 0)} ending in a collision")
    evl = evals(long_)
    if evl:
        top = max(x[2] for x in evl)
        # "never" only when every periodic evaluation of curves.json is below LEFT_SUCCESS.
        periodic = (f"periodic greedy success never reached {pct(LEFT_SUCCESS, 0)}, at most "
                    f"{pct_auto(top)}" if top < LEFT_SUCCESS else
                    f"periodic greedy success reached {pct_auto(top)} on the way")
        second = (f"  - a {l_min}-minute run with the same settings {end} ({periodic}).",)
    else:
        last = long_["summary"]["last_counters"]["eval_success"]
        second = (f"  - a {l_min}-minute run with the same settings {end} (the last periodic "
                  f"greedy evaluation gave {pct_auto(last)}; the curve is in",
                  "    `pointpairs-a2c-long/fleet-code-advantage/eval_success.png`).")
    return list(first) + list(second)


def summary(D):
    M = D[MAIN]
    loop, fleet, sparse = run(M, "paper-loop"), run(M, "fleet"), run(M, "fleet-sparse")
    code, code_900 = run(M, "fleet-code-advantage"), code_long(D)
    xl, xf, xs = loop["result"], fleet["result"], sparse["result"]
    geo = geometry(loop)
    for r in (loop, fleet):
        need(collision_policy(r["result"]), f"{r['path']} ends at a collision policy (greedy "
             f"success < {pct(COLLISION_SUCCESS, 0)}, >= {pct(COLLISION_SHARE, 0)} collisions)")
    need(xl["return_901_1000"] > xl["return_first_100"], "paper-loop's return rises")
    need(cfg(sparse, "env.reward.distance_gain") == 0, "fleet-sparse runs with K = 0")
    need(xs["eval_success_rate"] >= LEFT_SUCCESS, "fleet-sparse learns to reach")
    need(xl["episodes"] >= PAPER_EPISODES, "paper-loop trains the paper's episode count")
    need(xl["learner_s_to_episode_1000"] is not None and xf["learner_s_to_episode_1000"] is not None,
         "both loops reached episode 1000")
    fleet_min = minutes(cfg(fleet, "run.max_seconds"))
    ep_len = [r["summary"]["last_counters"]["ep_len"] for r in (loop, fleet)]
    lvl = level_off(sparse)
    level_text = (f"Its returns level off after about {lvl[0] / 60:.0f} minutes." if lvl else
                  "Its returns level off well before the end (`fleet-sparse/episode_return.png`).")
    return [
        f"**Summary.** With the paper's settings, navfleet's learner reaches episode "
        f"{PAPER_EPISODES} after {f0(xl['learner_s_to_episode_1000'])} s with the paper's",
        f"own loop (one world, one update per step), or after {f0(xf['learner_s_to_episode_1000'])} s "
        f"with the fleet (learner time to episode {PAPER_EPISODES} in both; see Results). The "
        "accumulated reward rises",
        f"from about {f0(xl['return_first_100'])} to about {f0(xl['return_901_1000'])} within those "
        f"{PAPER_EPISODES} episodes, which looks like Fig. 2b's convergence.",
        "The evaluation shows what was learned: **a collision policy.** The agent drives into an",
        f"obstacle soon after the start: at the end of training its episodes last {span(ep_len, f0)} "
        "steps on average",
        f"(the last 100), greedy evaluation succeeds in {pct_span([xl['eval_success_rate'], xf['eval_success_rate']], 0)} "
        f"of attempts, and {pct_span([collision_share(xl), collision_share(xf)], 0)} of attempts end",
        "in a collision. This is the optimum of the reward as the paper states it whenever the goal "
        "cannot be",
        f"reached reliably: the per-step distance term makes every step cost about "
        f"{g(geo['step_cost'])}, so ending the episode",
        f"early with {g(PAPER_COLLISION_REWARD)} beats a long wander. {minutes_word(fleet_min)} "
        f"minutes of fleet training ({kilo(xf['episodes'])} episodes,",
        f"{mega(xf['env_steps'])} env steps) ends at the same policy. Two variants were checked:",
        f"- **Without the distance term (K = {g(cfg(sparse, 'env.reward.distance_gain'))}),** "
        f"reaching is the only way to beat {g(PAPER_COLLISION_REWARD)}. The agent then",
        f"  learns to reach: {pct_auto(xs['eval_success_rate'])} greedy success after "
        f"{minutes(cfg(sparse, 'run.max_seconds'))} minutes. {level_text}",
        "- **With the terminal-step advantage of the paper's published code** (a collision is "
        "penalised by",
        f"  its {g(PAPER_COLLISION_REWARD)} with no baseline), the results were not repeatable:",
    ] + code_advantage_summary(code, code_900) + [
        "",
        "  That rule therefore does not explain the paper's convergence by itself. Why the paper's "
        "agent",
        "  converged, if its curve shows reaching at all, is not established here.",
        "",
    ]


def setup(D):
    M = D[MAIN]
    loop, fleet = run(M, "paper-loop"), run(M, "fleet")
    for r in M["runs"]:
        check_paper_settings(r)
    world = read_toml(os.path.join(ROOT, WORLD_FILE))
    c = lambda key, default=None: cfg(loop, key, default)
    need(c("env.world.random_obstacles.count") == world["world"]["random_obstacles"]["count"] and
         c("env.lidar.num_rays") == world["lidar"]["num_rays"],
         f"the runs' world is {WORLD_FILE}")
    need(c("env.robot.start.kind") == "uniform", "uniform start")
    need(c("env.episode.time_limit", "truncate") == "truncate", "the time limit is bootstrapped")
    need(c("learner.network.local_notion.shuffle") == "per_sample", "shuffle per sample")
    need(c("learner.network.local_notion.goal_dim") == 2, "2-D goal input")
    ln = lambda k: c(f"learner.network.local_notion.{k}")
    speed, dt = c("env.robot.model.speed"), c("env.robot.action_dt")
    shape = c("env.world.random_obstacles.shapes")[0]
    a = lambda k: c(f"learner.a2c.{k}")
    for r in M["runs"]:
        for k in ("value_coef", "entropy_coef", "adam_eps", "max_grad_norm"):
            need(cfg(r, f"learner.a2c.{k}") == a(k), f"{r['path']}: learner.a2c.{k} = {a(k)}")
    fleet_min = minutes(cfg(fleet, "run.max_seconds"))
    return [
        "## Setup",
        "",
        "| | point-pairs paper | here |",
        "|---|---|---|",
        f"| world | random obstacles, goal, 2D | `{WORLD_FILE}`: {g(c('env.world.boundary.width'))} x "
        f"{g(c('env.world.boundary.height'))} m, {c('env.world.random_obstacles.count')} "
        f"{shape['kind']}s r = {g(shape['radius'])} m regenerated every episode, uniform start and "
        f"goal (>= {g(c('env.episode.target_min_distance'))} m apart) |",
        f"| robot | holonomic, no orientation, up/down/left/right at {g(PAPER_SPEED)} m/s | same; "
        f"{g(dt)} s per action ({g(speed * dt)} m), radius {g(c('env.robot.radius'))} m, overlap "
        f"checked every {g(round(100 * speed * dt / c('env.robot.substeps'), 6))} cm |",
        f"| LiDAR | Cartesian (x_i, y_i) points, m not given | {c('env.lidar.num_rays')} rays over "
        f"{g(c('env.lidar.fov_deg'))} deg, {g(c('env.lidar.max_range'))} m range, points relative "
        "to the robot |",
        "| goal input | p_robot - p_goal | same |",
        f"| reward | +{g(PAPER_REACH_REWARD)} reach (< {g(PAPER_REACH_DISTANCE)} m), "
        f"{g(PAPER_COLLISION_REWARD)} collision, else K * distance, K = {g(PAPER_K)} | same "
        f"(`kind = \"{c('env.reward.kind')}\"`) |",
        f"| episode end | reach or collision | same, plus a {c('env.episode.max_steps')}-step time "
        "limit (bootstrapped, not terminal) |",
        "| network | shuffle layer, per-pair mini layers, MLP, actor and critic heads | "
        f"`encoder = \"{c('learner.network.encoder')}\"`, sizes of the paper's code (pair "
        f"{'->'.join(str(x) for x in [2] + ln('pair_hidden'))}, "
        f"{'-'.join(str(x) for x in ln('lidar_hidden'))}, with goal "
        f"{'-'.join(str(x) for x in ln('trunk_hidden'))}, heads "
        f"{'-'.join(str(x) for x in ln('head_hidden'))}), shuffle fresh per sample |",
        f"| A2C | lr {sci(PAPER_LR)}, gamma {g(PAPER_GAMMA)} | same; value weight "
        f"{g(a('value_coef'))} and entropy weight {g(a('entropy_coef'))} from the paper's code "
        f"(`algorithms/a2ci.py`), Adam eps {sci(a('adam_eps'))}, gradient clip "
        f"{g(a('max_grad_norm'))} |",
        f"| episodes | {PAPER_EPISODES} | {c('run.max_episodes')} (`run.max_episodes`) for "
        f"`paper-loop`; {fleet_min} minutes for the fleet runs |",
        "",
        "The paper gives no world sizes. They follow the author's simulator",
        f"(github EmanuelSamir/simple-2d-robot-lidar, see the comments in "
        f"`{os.path.basename(WORLD_FILE)}`).",
        "",
    ]


def runs_and_protocol(D):
    M = D[MAIN]
    loop, fleet = run(M, "paper-loop"), run(M, "fleet")
    sparse, code = run(M, "fleet-sparse"), run(M, "fleet-code-advantage")
    L = cfg
    need(L(loop, "actor.num_envs") == 1 and L(loop, "actor.batch_len") == 1 and
         loop["summary"]["actors"] == 1, "paper-loop: 1 actor, 1 world, transitions one by one")
    need(L(code, "learner.a2c.terminal_advantage") == "reward",
         "fleet-code-advantage: terminal_advantage = reward")
    for r in (fleet, sparse):
        need(L(r, "learner.a2c.terminal_advantage", "baseline") == "baseline",
             f"{r['path']}: the baseline at terminal steps")
    for r in (sparse, code):
        for k in ("actor.num_envs", "learner.a2c.n_steps", "learner.a2c.batch_segments",
                  "run.max_seconds"):
            need(L(r, k) == L(fleet, k), f"{r['path']}: {k} as fleet's")
    s_main, others, s_long, machines, conditions, (t0, t1), (l0, l1) = provenance(D)
    long_s = cfg(code_long(D), "run.max_seconds")
    return [
        "Runs (`scripts/pointpairs-a2c.sh`, configs in `configs/experiments/pointpairs_a2c.toml` "
        "plus the",
        "`--set`s below; each run's resolved `config.toml` is in its folder):",
        "",
        "- **`paper-loop`**: the paper's own loop on navfleet: "
        f"{loop['summary']['actors']} actor with {L(loop, 'actor.num_envs')} world, transitions "
        "sent one by",
        f"  one, an update after every step (`n_steps = {L(loop, 'learner.a2c.n_steps')}`, "
        f"`batch_segments = {L(loop, 'learner.a2c.batch_segments')}`), "
        f"{L(loop, 'run.max_episodes')} episodes.",
        f"- **`fleet`**: the navfleet way: {fleet['summary']['actors']} actors x "
        f"{L(fleet, 'actor.num_envs')} worlds, segments of {L(fleet, 'learner.a2c.n_steps')} steps, "
        f"{L(fleet, 'learner.a2c.batch_segments')} segments per update,",
        f"  {g(L(fleet, 'run.max_seconds'))} s.",
        f"- **`fleet-sparse`**: as `fleet` with K = {g(L(sparse, 'env.reward.distance_gain'))} "
        f"(`env.reward.distance_gain = {g(L(sparse, 'env.reward.distance_gain'))}`). This is a "
        "deviation",
        "  from the paper, made to test the explanation above.",
        "- **`fleet-code-advantage`**: as `fleet` with `learner.a2c.terminal_advantage = "
        f"\"{L(code, 'learner.a2c.terminal_advantage')}\"`. This is",
        "  the paper's code's rule `advantage = r + (1 - done)(gamma V(s') - V(s))`: a terminal "
        "step's",
        "  advantage is its reward with no baseline, and that step does not train the value.",
        "",
        "Evaluation: `launcher eval --world train` uses the LiDAR-spec study's protocol (§3.2) in the",
        "point-pairs paper's world:",
        "- greedy (argmax) policy;",
        "- a new goal in the same world after each reach;",
        f"- a new random world after each collision, or after {EVAL_MAX_STEPS} steps without "
        "reaching;",
        f"- {EVAL_TARGETS} targets, or {EVAL_MAX_ATTEMPTS} attempts, whichever comes first.",
        "",
        "Success = targets reached / attempts.",
        "",
        f"- Command: `{s_main['command']}`",
        f"  (`FLEET_SECONDS={g(L(fleet, 'run.max_seconds'))}` default, `SEED={seed(loop)}`; run "
        f"names as arguments select runs). About {session_minutes(s_main):.0f} minutes",
        f"  for {for_runs(M, s_main)}.",
    ] + [f"  Rerun: `{s['command']}`, about {session_minutes(s):.0f} minutes for {for_runs(M, s)}."
         for s in others] + [
        f"  The {g(long_s)} s run: `{s_long['command']}`.",
        f"- Machine: {machines}. Runs {when(t0, t1)} UTC (the {g(long_s)} s run "
        f"{when(l0, l1, date(t0), at=True)})"
        + (f", {conditions.pop()}." if len(conditions) == 1 else "."),
        "",
    ]


def for_runs(data, s):
    """'all four' or the runs of a session."""
    if len(s["runs"]) == len(data["runs"]):
        return f"all {word(len(s['runs']))}"
    return ", ".join(f"`{d}`" for d in s["runs"])


def when(t0, t1, known_date=None, at=False):
    """'on D between T0 and T1', or 'at T0-T1' with at; the date is left out when it is
    known_date, and both dates are given when they differ."""
    if date(t0) != date(t1):
        return f"between {date(t0)} {hhmm(t0)} and {date(t1)} {hhmm(t1)}"
    on = "" if date(t0) == known_date else f"on {date(t0)} "
    return f"{on}at {hhmm(t0)}-{hhmm(t1)}" if at else f"{on}between {hhmm(t0)} and {hhmm(t1)}"


def provenance(D):
    """The sessions of the main and 900 s directories, the machines they ran on, their window."""
    M = D[MAIN]
    s_main = session_of(M, "paper-loop")
    others = [s for s in M["prov"]["sessions"] if s is not s_main]
    s_long = session_of(D[LONG], "fleet-code-advantage")
    sessions = M["prov"]["sessions"] + [s_long]
    kinds = []
    for s in sessions:
        if machine(s["machine"]) not in kinds:
            kinds.append(machine(s["machine"]))
    long_label = f"the {g(cfg(code_long(D), 'run.max_seconds'))} s run"
    label = lambda s, d: long_label if s is s_long else f"`{d}`"
    if len(kinds) == 1:
        machines = kinds[0]
    else:
        machines = "; ".join(
            f"{k} ({', '.join(label(s, d) for s in sessions if machine(s['machine']) == k for d in s['runs'])})"
            for k in kinds)
    conditions = {s.get("conditions") for s in sessions} - {None}
    if len({s.get("conditions") for s in sessions}) != 1:
        conditions = set()
    t0, t1 = window(M, [r["dir"] for r in M["runs"]])
    l0, l1 = window(D[LONG], ["fleet-code-advantage"])
    return s_main, others, s_long, machines, conditions, (t0, t1), (l0, l1)


def code_long(D):
    return run(D[LONG], "fleet-code-advantage")


RESULT_COLUMNS = ["run", "wall-clock", "episodes", "env steps", "updates", "return, episodes 1-100",
                  "return, 901-1000", "return, last 1000", "final entropy", "eval success",
                  "eval collisions / time-outs", "steps per target"]
STRICT_COLUMNS = ["run", "seed", "wall-clock", "episodes", "env steps", "updates",
                  "return, episodes 1-100", "return, 901-1000", "return, last 1000",
                  "final entropy", "policy lag, mean of the last window / max", "segments dropped",
                  "eval success", "eval collisions / time-outs", "steps per target"]


def results(D):
    M = D[MAIN]
    loop, fleet = run(M, "paper-loop"), run(M, "fleet")
    long_ = code_long(D)
    long_s = g(cfg(long_, "run.max_seconds"))
    rows = [r for r in M["runs"] if r["name"] in DEFAULT_RUNS] + [long_]
    label = lambda r: (f"fleet-code-advantage, {long_s} s (`{LONG}/`)" if r is long_
                       else r["result"]["run"])
    xl, xf = loop["result"], fleet["result"]
    t1000 = xl["learner_s_to_episode_1000"]
    need(xl["episodes"] >= PAPER_EPISODES and xf["learner_s_to_episode_1000"] is not None,
         "both loops reached episode 1000")
    worlds = fleet["summary"]["actors"] * cfg(fleet, "actor.num_envs")
    per_update = cfg(fleet, "learner.a2c.n_steps") * cfg(fleet, "learner.a2c.batch_segments")
    return [
        "## Results",
        "",
    ] + table(rows, RESULT_COLUMNS, label) + [
        "",
        "(Returns are accumulated, undiscounted rewards. Final entropy is in nats, the maximum for "
        f"{PAPER_ACTIONS}",
        f"actions is {math.log(PAPER_ACTIONS):.3f}. `docs/results/{MAIN}/table.md` is the script's "
        "own copy.)",
        "",
        f"**Wall-clock against the paper's {PAPER_HOURS} hours.** `paper-loop` ran the paper's "
        f"{PAPER_EPISODES} episodes in {f1(xl['train_wall_s'])} s of",
        f"launcher wall-clock; the learner reached episode {PAPER_EPISODES} after {f1(t1000)} s. "
        f"That is about {about(PAPER_HOURS * 3600 / t1000)} times faster",
        "than the paper. The per-step loop is latency-bound: about "
        f"{about(loop['summary']['updates_per_s_mean'])} updates/s and "
        f"{about(loop['summary']['env_steps_per_s_mean'])} env steps/s",
        f"(means after a {WARM_UP_S} s warm-up).",
        "",
        f"The fleet reaches episode {PAPER_EPISODES} after {f1(xf['learner_s_to_episode_1000'])} s. "
        f"Its first {PAPER_EPISODES} episodes are not comparable with the",
        f"paper's: {worlds} worlds run at once, so they are the first to *end*, which favours short "
        "episodes. Its",
        f"throughput is about {about_kilo(fleet['summary']['env_steps_per_s_mean'])} env steps/s "
        f"and {about(fleet['summary']['updates_per_s_mean'])} updates/s of {per_update} transitions "
        "each. In "
        f"{minutes(cfg(fleet, 'run.max_seconds'))} minutes the fleet",
        f"ran about {about(xf['episodes'] / PAPER_EPISODES)} times the paper's episode count.",
        "",
    ]


def figures(D):
    M = D[MAIN]
    names = [r["name"] for r in M["runs"] if r["name"] in DEFAULT_RUNS]
    files = ["episode_return_first_1000", "episode_return_per_episode", "episode_length",
             "episode_return", "eval_success", "loss", "throughput"]
    for r in M["runs"]:
        for f in files:
            need(os.path.exists(os.path.join(RESULTS, r["path"], f + ".png")),
                 f"{r['path']}/{f}.png exists")
    first = [f"`{n}/episode_return_first_1000.png`" for n in names]
    return [
        f"### Figures (PNG and SVG in `docs/results/{MAIN}/<run>/`)",
        "",
        f"- Fig. 2b, first {PAPER_EPISODES} episodes (the paper's span):",
        "  " + ", ".join(first[:2]) + ",",
        "  " + ", ".join(first[2:]) + ".",
        "- Fig. 2b over the whole run (one point per episode up to 1000, then per 100):",
        "  `<run>/episode_return_per_episode.png`.",
        "- Mean episode length and return of the last 100 episodes against env steps, periodic "
        "greedy",
        "  evaluation, loss and throughput: `<run>/episode_length.png`, `episode_return.png`,",
        "  `eval_success.png`, `loss.png`, `throughput.png`.",
        "",
        f"![paper-loop, first {PAPER_EPISODES} episodes]({MAIN}/paper-loop/episode_return_first_1000.png)",
        f"![fleet-sparse, whole run]({MAIN}/fleet-sparse/episode_return_per_episode.png)",
        "",
    ]


def evidence(D):
    M = D[MAIN]
    loop, fleet = run(M, "paper-loop"), run(M, "fleet")
    xl, xf = loop["result"], fleet["result"]
    c = loop["curves"]
    if c and c["first_1000_per_100"]["episode"]:
        p = c["first_1000_per_100"]
        first_len = p["len_mean"][0]
        target = xl["return_901_1000"]
        # The first block of 100 from which every block is within 5 of episodes 901-1000's mean.
        ok = [all(v >= target - 5 for v in p["return_mean"][i:]) for i in range(len(p["episode"]))]
        k = ok.index(True)
        wander = (f"  They are about {f0(first_len)} steps of near-random motion, mostly ending in a "
                  "collision.")
        rise = (f"- Within roughly {100 * k} episodes the return rises to about {f0(target)} and "
                "stays there." if k else
                f"- From the first 100 episodes on the return is about {f0(target)}.")
    else:
        wander = ("  They are long stretches of near-random motion, mostly ending in a collision "
                  "(`paper-loop/episode_length.png`).")
        rise = (f"- Within the first few hundred episodes the return rises to about "
                f"{f0(xl['return_901_1000'])} (episodes 901-1000) and stays there "
                "(`paper-loop/episode_return_first_1000.png`).")
    need(xf["entropy_final"] < LOW_ENTROPY, f"fleet's final entropy is below {g(LOW_ENTROPY)} nats "
         "(nearly deterministic)")
    low_after = entropy_low_after(fleet)
    if low_after is not None:
        ent = [f"- In `fleet` the policy entropy is below {g(LOW_ENTROPY)} nats after {f0(low_after)} s "
               f"(a uniform choice of the {PAPER_ACTIONS} actions has {math.log(PAPER_ACTIONS):.3f}) "
               f"and ends at {xf['entropy_final']:.3f}. The policy is then nearly deterministic."]
    else:
        ent = [f"- In `fleet` the policy entropy ends at {xf['entropy_final']:.3f} nats, against "
               f"{math.log(PAPER_ACTIONS):.3f} for a uniform choice of the {PAPER_ACTIONS} actions:",
               "  the policy is nearly deterministic. How soon it got there is not shown here (the "
               "runs' metrics",
               "  curves were not kept, and no figure plots the entropy)."]
    steps = [xl["eval_steps_per_target"], xf["eval_steps_per_target"]]
    return [
        "## What the agent learned, and why",
        "",
        "**The evidence.**",
        f"- In `paper-loop`, the first 100 episodes average {f1(xl['return_first_100'])}.",
        wander,
        rise,
        f"  Episode length falls to about {f0(loop['summary']['last_counters']['ep_len'])} steps "
        "(the last 100 episodes).",
    ] + ent + [
        f"- Greedy evaluation ends {pct_span([collision_share(xl), collision_share(xf)], 0)} of "
        "attempts in a collision; the few targets it",
        f"  reaches take {span(steps, f1)} steps on average.",
        "",
    ]


def argument(D):
    M = D[MAIN]
    loop, fleet, sparse = run(M, "paper-loop"), run(M, "fleet"), run(M, "fleet-sparse")
    xf, xs = fleet["result"], sparse["result"]
    geo = geometry(loop)
    need(geo["p_cross"] > 0.5, "a straight run crosses an obstacle more often than not")
    stored = [r for D_ in (D[MAIN], D[LONG], D[STRICT]) for r in D_["runs"]]
    # The runs with K < 0 in the main runs' world (read from each run's config.toml), so a
    # different world (the author's) does not enter the range.
    k_runs = [r for r in stored if cfg(r, "env.reward.distance_gain") != 0 and
              in_world(r, WORLD_FILE)]
    need(all(cfg(r, "env.reward.distance_gain") < 0 for r in k_runs), "K != 0 means K < 0")
    first100 = [r["result"]["return_first_100"] for r in k_runs]
    fleet_k = [r for r in k_runs if r["name"].startswith("fleet")]
    wander901 = [r["result"]["return_901_1000"] for r in fleet_k]
    t901 = max(r["result"]["learner_s_to_episode_1000"] for r in fleet_k)
    need(max(first100 + wander901) < xf["return_last_1000"],
         "wandering costs more than the collision policy's return")
    c = PAPER_COLLISION_REWARD
    need(xs["return_first_100"] == c, "fleet-sparse's first 100 episodes all collide")
    reach_share = (xs["return_last_1000"] - c) / (PAPER_REACH_REWARD - c)
    lvl = level_off(sparse)
    last_periodic = sparse["summary"]["last_counters"]["eval_success"]
    if lvl:
        ev = [x[2] for x in (evals(sparse) or []) if x[0] >= lvl[0]]
        level = [f"- the training return levelled off at about {f0(lvl[2])} after about "
                 f"{kilo(lvl[1])} episodes ({lvl[0] / 60:.0f} minutes), and",
                 f"  periodic greedy success stayed at {pct_span(ev, 0)} from then on."]
    else:
        level = [f"- the training return levelled off at about "
                 f"{f0(sparse['summary']['last_counters']['ep_return'])} well before the end, and "
                 "periodic greedy success",
                 "  stayed near its final level from then on (`fleet-sparse/episode_return.png`, "
                 "`fleet-sparse/eval_success.png`;",
                 f"  the last periodic evaluation gave {pct_auto(last_periodic)})."]
    return [
        "**The argument.** Under the paper's reward as stated, a step costs K * distance, about "
        f"{g(geo['step_cost'])} at the",
        f"typical {geo['typical']} m from the goal, and nothing forces the episode to last.",
        "- A policy that cannot yet reach the goal does best by colliding at once: "
        f"{g(PAPER_COLLISION_REWARD)} plus a few",
        f"  steps' cost, about {f0(xf['return_last_1000'])} here (`fleet`, the last 1000 episodes).",
        "- Wandering, which is what the initial policy does, costs more: the first 100 episodes of "
        "the",
        f"  runs with K < 0 in `{os.path.basename(WORLD_FILE)}` ({len(k_runs)} runs) average "
        f"{span(first100, f1)}, and episodes 901-1000 of the fleet runs "
        f"(all within their first {f0(t901)} s) {span(wander901, f1)}.",
        f"- Reaching a goal {geo['typical']} m away costs about {geo['typical']} m / "
        f"{g(geo['step'])} m * {g(geo['mean_cost'])} = {g(geo['reach_cost'])} in distance terms, "
        "against",
        f"  +{g(PAPER_REACH_REWARD)} for arriving. It pays only when it succeeds, and a straight run "
        "crosses an obstacle more",
        f"  often than not in this world: about {geo['count']} * {g(geo['width'])} m / "
        f"{g(geo['w'] * geo['h'])} m^2 = {g(round(geo['density'], 3))} obstacles per metre.",
        "",
        "A2C with a correct baseline therefore climbs to the collision optimum quickly, and nothing "
        "pulls",
        f"it out. {entropy_sentence(stored)} In `fleet-sparse`, colliding costs {g(c)}",
        "however early it happens, so it no longer pays. The same learner then learns to reach:",
        f"- training return rises from {f0(xs['return_first_100'])} (all collisions) to "
        f"{f1(xs['return_last_1000'])}, i.e. about {pct(reach_share, 0)} of episodes reach",
        "  (time-outs, which score 0, would lower that share);",
        f"- greedy evaluation succeeds {pct_auto(xs['eval_success_rate'])} of the time, with "
        f"{f1(xs['eval_steps_per_target'])} steps per target;",
    ] + level + [""]


def runs_label(runs):
    """'`paper-loop`, `fleet` and the 9 runs of the strict section' (runs outside the strict
    directory by name, the strict directory's by count)."""
    names = []
    for r in runs:
        if not r["path"].startswith(STRICT + "/"):
            n = f"`{r['name']}`" + (" (900 s)" if r["path"].startswith(LONG + "/") else "")
            if n not in names:
                names.append(n)
    n_strict = sum(r["path"].startswith(STRICT + "/") for r in runs)
    if n_strict:
        names.append(f"the {word(n_strict)} runs of the strict section" if n_strict > 1 else
                     "one run of the strict section")
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def entropy_sentence(stored):
    """Where the policy's final entropy is low: the baseline runs with K < 0 (all at the collision
    policy), split at LOW_ENTROPY. Loss of exploration is offered as the likely explanation only
    for the low ones; the stored data have no entropy curves, so nothing is said about timing."""
    base = [r for r in stored if cfg(r, "env.reward.distance_gain") != 0 and
            cfg(r, "learner.a2c.terminal_advantage", "baseline") == "baseline"]
    for r in base:
        need(collision_policy(r["result"]), f"{r['path']} ends at the collision policy")
    low = [r for r in base if r["result"]["entropy_final"] < LOW_ENTROPY]
    high = [r for r in base if r["result"]["entropy_final"] >= LOW_ENTROPY]
    ent = lambda rs: span([r["result"]["entropy_final"] for r in rs], lambda v: f"{v:.3f}")
    out = []
    if low:
        out.append(f"In {runs_label(low)} the final entropy is {ent(low)} nats: the policy is "
                   "nearly deterministic, and the likely explanation there is that it became so "
                   "before it found reaching.")
    if high:
        out.append(f"In {runs_label(high)} the final entropy is still {ent(high)} nats (of "
                   f"{math.log(PAPER_ACTIONS):.3f}), so a loss of exploration does not explain "
                   f"{'those runs' if len(high) > 1 else 'that run'}.")
    return " ".join(out)


def code_advantage_detail(D):
    """The third of the differences listed: the paper's code's terminal-step advantage."""
    code, long_ = run(D[MAIN], "fleet-code-advantage"), code_long(D)
    x, xl = code["result"], long_["result"]
    every = cfg(code, "eval.interval_s")
    targets = cfg(code, "eval.targets")
    final = (f"{pct_auto(x['eval_success_rate'])} for the final checkpoint ({x['eval_targets']} of "
             f"{x['eval_attempts']} attempts, {x['eval_timeouts']} time-outs)")
    ev = evals(code)
    out = [
        "3. The advantage at terminal steps in the paper's code (no baseline): "
        "`fleet-code-advantage`.",
        f"   - Under it, a collision always scores {g(PAPER_COLLISION_REWARD)}, however bad the "
        "state's value.",
    ]
    if ev:
        exc = excursions(ev)  # not empty: code_advantage_summary checked it
        t_leave, steps_leave = exc[0][0][0], exc[0][0][1]
        b = bins_10s(code) or []
        ep_leave = max((e for t, _, e in b if t <= t_leave), default=None)
        pre = [e for e in ev if e[0] < t_leave]
        peak = max(ev, key=lambda e: e[2])
        after = [e for e in ev if e[0] > peak[0]]
        low = min(after, key=lambda e: e[2]) if after else None
        eps = f", about {kilo(ep_leave)} episodes" if ep_leave else ""
        out += [
            f"   - The agent held the collision policy for about {f0(t_leave)} s "
            f"({f0(steps_leave / 1e6)} M env steps{eps}).",
            f"   - It then left it {times_word(len(exc))}. Periodic greedy success, {targets} "
            f"targets every {g(every)} s:",
            f"     - at most {pct_auto(max(e[2] for e in pre))} up to {f0(pre[-1][0])} s;",
            f"     - {pct_auto(peak[2])} at {f0(peak[0])} s;",
        ]
        if low and low is ev[-1]:
            out.append(f"     - {pct_auto(low[2])} at {f0(low[0])} s (the last periodic evaluation);")
        elif low:
            out.append(f"     - {pct_auto(low[2])} at {f0(low[0])} s and "
                       f"{pct_auto(ev[-1][2])} at {f0(ev[-1][0])} s;")
        out.append(f"     - {final}.")
        if b:
            before = [r for t, r, _ in b if t < t_leave][-3:]
            during = [r for t, r, _ in b if t >= t_leave]
            if before and during:
                fell = b[-1][1] < max(during) - 2
                out.append(f"   - Training returns (10 s means) rose from about {f0(before[-1])} to "
                           f"{f0(max(during))} over the same period, then "
                           f"{'fell back to' if fell else 'ended at'} {f0(b[-1][1])}.")
    else:
        last = code["summary"]["last_counters"]["eval_success"]
        out += [
            "   - The agent held the collision policy for most of the run, then left it, "
            "unstably: periodic",
            f"     greedy success ({targets} targets every {g(every)} s) rose and fell back "
            "(`fleet-code-advantage/eval_success.png`;",
            "     the run's evaluation log was not kept, so the times are not given here):",
            f"     - {pct_auto(last)} at the last periodic evaluation;",
            f"     - {final}.",
            "   - Training returns rose and fell back over the same period",
            "     (`fleet-code-advantage/episode_return.png`).",
        ]
    evl = evals(long_)
    if evl:
        periodic = (f"Periodic greedy success was {pct_span([e[2] for e in evl], 0)} over the run "
                    f"(curves.json), with {pct_auto(xl['eval_success_rate'])} at the end.")
    else:
        periodic = ("The last periodic greedy evaluation gave "
                    f"{pct_auto(long_['summary']['last_counters']['eval_success'])} (the curve is in "
                    "`pointpairs-a2c-long/fleet-code-advantage/eval_success.png`), the final "
                    f"checkpoint {pct_auto(xl['eval_success_rate'])}.")
    need(xl["eval_timeouts"] > 0, "the 900 s run's evaluation has time-outs")
    out += [
        f"   - The same settings for {g(cfg(long_, 'run.max_seconds'))} s "
        f"(`{LONG}/fleet-code-advantage/`): {mega(xl['episodes'])} episodes,",
        f"     {mega(xl['env_steps'])} env steps. {periodic}",
        f"     The entropy fell to {xl['entropy_final']:.3f}, and {xl['eval_timeouts']} of the "
        f"{xl['eval_attempts']} evaluation attempts timed out"
        + ("." if collision_policy(xl) else
           f"; only {xl['eval_collisions']} ({pct(collision_share(xl), 0)}) ended in a collision, "
           "so it did not end at the collision policy."),
        f"     A robot that must move every step and neither collides nor reaches in "
        f"{EVAL_MAX_STEPS} steps is presumably moving back and",
        "     forth; the paths were not inspected.",
        "     (The runs are not bit-reproducible: actor and learner timing differ from run to run.)",
        "",
        "   So the rule can let the agent leave the collision policy, but not reliably, and it is "
        "biased",
        "   (it never trains the value of pre-terminal states towards the penalty). It does not "
        "explain",
        "   the paper's curve by itself.",
    ]
    return out


def why(D):
    M, S = D[MAIN], D[STRICT]
    loop = run(M, "paper-loop")
    xl = loop["result"]
    author = seeds_of(S, "paper-loop-author-strict")
    need(author, "the author's-world runs exist")
    a = author[0]
    for r in author:
        need(collision_policy(r["result"]), f"{r['path']} ends at the collision policy")
    need(cfg(a, "env.episode.time_limit") == "terminate", "the author's world's limit terminates")
    return [
        "**Why the paper's agent may have converged (not established).** These differences remain "
        "between the",
        "paper's experiment and this one. The first two were probed, the third has its own runs, "
        "and the",
        "last two were not tested:",
        "1. World parameters. The paper gives none. The author's simulator at the goal-sampling "
        "version uses",
        f"   {cfg(a, 'env.world.random_obstacles.count')} obstacles, a {g(cfg(a, 'env.robot.radius'))} m "
        f"robot, {cfg(a, 'env.lidar.num_rays')} rays and a {cfg(a, 'env.episode.max_steps')}-step "
        f"limit. A {PROBE_AUTHOR_S} s probe with those settings",
        "   (not in the table, its data not kept) also ended in early collisions; so did "
        f"{word(len(author))} strict lock-step runs in",
        f"   `{AUTHOR_WORLD_FILE}` (section \"Strict on-policy lock-step\" below).",
        "2. The update: the paper's code updates after every single step with the two forward "
        "passes it",
        f"   makes. `paper-loop` does the same, up to a policy lag of about "
        f"{f0(xl['policy_lag_mean_final'])} versions (see below). It",
        "   reached the same collision policy.",
    ] + code_advantage_detail(D) + [
        f"4. The learning rate: the paper's code's default is {sci(PAPER_CODE_LR)}, but the paper "
        f"says {sci(PAPER_LR)}, which is used",
        "   here.",
        f"5. What Fig. 2b plots. A rise from about {f0(xl['return_first_100'])} to about "
        f"{f0(xl['return_901_1000'])} is itself \"convergence to higher",
        "   rewards\". Without the figure's numbers, the paper's curve may show this same collision "
        "policy.",
        "",
        f"A higher entropy weight ({g(PROBE_ENTROPY_COEF)}) and the LiDAR-spec study's "
        f"potential-field reward were tried in {PROBE_S} s",
        "probes while investigating. Neither left the collision policy. They are not in the table, "
        "and their",
        "data were not kept.",
        "",
    ]


def strict(D):
    S = D[STRICT]
    unlocked = seeds_of(S, "paper-loop")
    locked = seeds_of(S, "paper-loop-strict")
    author = seeds_of(S, "paper-loop-author-strict")
    strict_runs = locked + author
    need(unlocked and locked and author, "the strict directory holds all three runs")
    a = author[0]
    for r in strict_runs:
        need(cfg(r, "learner.a2c.lock_step") is True and
             cfg(r, "learner.publish_every_updates") == 1, f"{r['path']}: lock-step on")
    for r in unlocked:
        need(not cfg(r, "learner.a2c.lock_step", False), f"{r['path']}: lock-step off")
    per_update = cfg(locked[0], "learner.a2c.n_steps") * cfg(locked[0], "learner.a2c.batch_segments")
    command_line = strict_provenance(D)
    # Checks of the bullets.
    for r in strict_runs:
        x = r["result"]
        need(x["updates"] == x["env_steps"] and x["segments_dropped"] == 0,
             f"{r['path']}: one update per env step, nothing dropped")
        need(x["policy_lag_max"] is not None and x["policy_lag_max"] <= 1,
             f"{r['path']}: policy lag at most 1")
    lagging = [r for r in strict_runs if r["result"]["policy_lag_max"] > 0]
    lag_text = []
    for r in lagging:
        c = r["curves"]
        windows = (f" (in {c['policy_lag']['windows_lagging']} of its {c['policy_lag']['windows']} "
                   "metrics windows)" if c else "")
        lag_text.append(f"`{r['name']}` seed {seed(r)}{windows}")
    clean = len(strict_runs) - len(lagging)
    if lagging:
        before_fix = all(strict_session_start(D, r) < LAG_RACE_FIXED_UTC for r in lagging)
        lag_sentence = [
            f"  steps) and dropped nothing. The policy lag was 0 throughout in {clean} of the "
            f"{len(strict_runs)} strict runs; in",
            f"  {' and '.join(lag_text)} at least one update trained on a step acted one version "
            "late (maximum",
            "  lag 1). " + LAG_RACE if before_fix else
            "  lag 1, in a run made after the fix of the race that caused it before: cause not found).",
        ]
    else:
        lag_sentence = ["  steps) and dropped nothing. The policy lag was 0 throughout in every "
                        "strict run."]
    ux = [r["result"] for r in unlocked]
    lx = [r["result"] for r in locked]
    rate = lambda rs: sum(r["summary"]["updates_per_s_mean"] for r in rs) / len(rs)
    all_x = [r["result"] for r in unlocked + strict_runs]
    for r in unlocked + strict_runs:
        need(collision_policy(r["result"]), f"{r['path']} ends at the collision policy")
    need(all(x["train_wall_s"] > max(u["train_wall_s"] for u in ux) for x in lx),
         "lock-step is slower than the unlocked loop")
    paper_world = [r["result"]["env_steps"] for r in unlocked + locked]
    author_steps = [r["result"]["env_steps"] for r in author]
    need(min(author_steps) > max(paper_world), "the author's world has longer episodes")
    return [
        "## Strict on-policy lock-step, and the author's world",
        "",
        "`learner.a2c.lock_step = true` (with `learner.publish_every_updates = 1`) makes the "
        "paper's loop",
        "strictly on-policy: the learner allows one batch of env steps (here "
        f"{word(per_update)} step{'s' if per_update != 1 else ''}) per update, and the",
        "pacing signal names the newest weights version, which the actor waits for before it steps "
        "again",
        f"(also before its first step). `{AUTHOR_WORLD_FILE}` is the author's own",
        f"simulator world: {cfg(a, 'env.world.random_obstacles.count')} obstacles, "
        f"{cfg(a, 'env.lidar.num_rays')} rays, a {g(cfg(a, 'env.robot.radius'))} m robot (read as "
        f"its radius) and a {cfg(a, 'env.episode.max_steps')}-step limit",
        "that terminates (`env.episode.time_limit = \"terminate\"`, new).",
        "",
        command_line + " The",
        f"script's table (`{STRICT}/table.md`):",
        "",
    ] + table(unlocked + locked + author, STRICT_COLUMNS) + [
        "",
        "What it shows:",
        "- **Lock-step holds.** Every strict run trained exactly one update per env step (updates "
        "= env",
    ] + lag_sentence + [
        f"  The unlocked `paper-loop` runs {span([x['policy_lag_mean_final'] for x in ux], f1)} "
        f"versions behind (max {span([x['policy_lag_max'] for x in ux], f0)}) and",
        f"  drops {span([x['segments_dropped'] for x in ux], lambda v: f'{v:,}')} segments as "
        "stale.",
        f"- **It costs time.** {span([x['train_wall_s'] for x in lx], f0)} s for "
        f"{PAPER_EPISODES:,} episodes against {span([x['train_wall_s'] for x in ux], f0)} s "
        "unlocked: each step waits for an",
        f"  update and the weights' round trip (~{about(rate(locked))} updates/s against "
        f"~{about(rate(unlocked))}).",
        "- **It does not change the outcome.** All runs end at the same collision policy: returns "
        f"{span([x['return_901_1000'] for x in all_x], f0)}",
        f"  in episodes 901-1000, greedy success {pct_span([x['eval_success_rate'] for x in all_x])}, "
        f"{pct_span([collision_share(x) for x in all_x], 0)} of attempts ending in a collision.",
    ] + identical_evals(D) + [
        f"- **The author's world** (strict, {len(author)} seeds) ends the same way: success "
        f"{pct_span([r['result']['eval_success_rate'] for r in author])}, with longer",
        f"  episodes (about {span(author_steps, lambda v: f'{v / 1000:.0f}')}k env steps for "
        f"{PAPER_EPISODES:,} episodes against {span(paper_world, lambda v: f'{v / 1000:.0f}')}k).",
        "",
        "So neither the policy lag of the unlocked loop nor the world's parameters explain why the "
        "paper",
        "reports convergence; the reward argument above stands.",
        "",
    ]


EVAL_KEYS = ("eval_targets", "eval_attempts", "eval_collisions", "eval_timeouts",
             "eval_steps_per_target", "eval_total_score")


def identical_evals(D):
    """Which stored runs have identical greedy evaluations (every count, the steps per target and
    the total score), with the caution that this says nothing about determinism."""
    stored = [r for d in (MAIN, LONG, STRICT) for r in D[d]["runs"]]
    groups = {}
    for r in stored:
        x = r["result"]
        need(all(k in x for k in EVAL_KEYS), f"{r['path']}/result.json has the evaluation's "
             "total score")
        groups.setdefault(tuple(x[k] for k in EVAL_KEYS), []).append(r)
    same = [rs for rs in groups.values() if len(rs) > 1]
    if not same:
        return ["  No two stored runs have identical greedy evaluations."]
    label = lambda r: (f"`{r['name']}` seed {seed(r)}" +
                       (" (unlocked)" if r["name"] == "paper-loop" else "") +
                       ("" if r["path"].startswith(STRICT + "/") else
                        f" (`{r['path'].split('/')[0]}/`)"))
    out = []
    for rs in same:
        x = rs[0]["result"]
        steps = [r["result"]["env_steps"] for r in rs]
        ents = [r["result"]["entropy_final"] for r in rs]
        need(len(set(steps)) == len(rs), f"the trainings of {', '.join(r['path'] for r in rs)} "
             "differ")
        out.append(
            f"  {' and '.join(label(r) for r in rs)} have bit-identical greedy evaluations "
            f"({x['eval_targets']}/{x['eval_attempts']} targets, total score "
            f"{x['eval_total_score']!r}), although their trainings differ "
            f"({' and '.join(f'{v:,}' for v in steps)} env steps, final entropy "
            f"{' and '.join(f'{v:.3f}' for v in ents)}).")
    many = len(same) > 1 or len(same[0]) > 2
    out.append(f"  This suggests that {'these' if many else 'both'} greedy policies reduce to the "
               "same fixed behaviour in the evaluation worlds, so equal evaluation scores do not "
               "show that training (or evaluation) is deterministic.")
    return out


# The policy lag of 1 seen in strict runs came from a race fixed on 2026-12-23: the learner's
# ingest thread counted a batch as received only after staging it, so a pacing level sent just
# after an update could undercount the received steps and grant a second step with the old
# weights. Runs started before the fix may show it; a lag in a later run is not explained.
LAG_RACE_FIXED_UTC = "2026-12-23T16:00Z"
LAG_RACE = ("These runs predate the fix of its cause (2026-12-23): the learner counted a batch as "
            "received only after staging it, so a pacing level sent just after an update could "
            "undercount the received steps and let the actor take a second step with the old "
            "weights.")


def strict_session_start(D, r):
    """When the session that made run `r` of the strict directory started (ISO UTC)."""
    for s in D[STRICT]["prov"]["sessions"]:
        if r["dir"] in s["runs"]:
            return s["started_utc"]
    raise Stale(f"{D[STRICT]['name']}/provenance.json names no session of {r['path']}")


def strict_provenance(D):
    """'Command: `...` (the `paper-loop` rows D T0-T1 UTC, ..., same machine, one run at a time).'"""
    S = D[STRICT]
    main_machine = session_of(D[MAIN], "paper-loop")["machine"]
    sessions = S["prov"]["sessions"]
    groups, shown_date = [], None
    for s in sessions:
        names = []
        for d in s["runs"]:
            n = run(S, None, d)["name"]
            if n not in names:
                names.append(n)
        label = ("the runs" if len(sessions) == 1 else
                 "the `paper-loop` rows" if names == ["paper-loop"] else
                 "the strict rows" if all(n.endswith("strict") for n in names) else
                 "the rows of " + ", ".join(f"`{n}`" for n in names))
        t0, t1 = window(S, s["runs"])
        d = "" if date(t0) == shown_date else f" {date(t0)}"
        shown_date = date(t1)
        span_ = f"{hhmm(t0)}-{hhmm(t1)}" if date(t0) == date(t1) else f"{hhmm(t0)}-{date(t1)} {hhmm(t1)}"
        note = f" {s['note']}" if s.get("note") else ""
        where = "" if s["machine"] == main_machine else f", on {machine(s['machine'])}"
        groups.append((s["command"], f"{label}{d} {span_} UTC{note}{where}"))
    same = all(s["machine"] == main_machine for s in sessions)
    conditions = {s.get("conditions") for s in sessions}
    tail = (", same machine" if same else "") + (
        f", {conditions.pop()}" if len(conditions) == 1 and None not in conditions else "")
    commands = {c for c, _ in groups}
    if len(commands) == 1:
        return f"Command: `{commands.pop()}` (" + ", ".join(x for _, x in groups) + tail + ")."
    return ("Commands: " + "; ".join(f"`{c}` ({x})" for c, x in groups) +
            (f" ({tail[2:]})" if tail else "") + ".")


def limits(D):
    M, S = D[MAIN], D[STRICT]
    loop, fleet = run(M, "paper-loop"), run(M, "fleet")
    code, long_ = run(M, "fleet-code-advantage"), code_long(D)
    need(all(r["dir"] == r["name"] for r in M["runs"]), f"one seed per run in {MAIN}/")
    need(code["result"]["eval_success_rate"] >= LEFT_SUCCESS and
         long_["result"]["eval_success_rate"] < COLLISION_SUCCESS,
         "the 900 s repeat disagrees with the 300 s run")
    xl, xf = loop["result"], fleet["result"]
    share = xl["segments_dropped"] / xl["env_steps"]  # 1-step segments: one per env step
    need(cfg(loop, "learner.a2c.n_steps") == 1, "paper-loop's segments are 1 step long")
    half = "half" if HALF[0] <= share <= HALF[1] else pct(share, 0)
    slack = (SLACK_FACTOR * max(cfg(loop, "actor.num_envs"), cfg(loop, "actor.batch_len")) *
             min(cfg(loop, "run.max_actors"), SLACK_MAX_ACTORS))
    unlocked = seeds_of(S, "paper-loop")
    s_strict = session_of(S, unlocked[0]["dir"])
    first3 = [run(M, n)["result"] for n in ("paper-loop", "fleet", "fleet-sparse")]
    need(all(x["eval_timeouts"] == 0 for x in first3), "no time-outs in the first three runs")
    fleet_drop = xf["segments_dropped"] * cfg(fleet, "learner.a2c.n_steps") / xf["env_steps"]
    # Whether paper-loop-strict reproduces the paper's lag 0, from its runs' policy_lag_max.
    locked = seeds_of(S, "paper-loop-strict")
    need(locked and all(r["result"]["policy_lag_max"] is not None for r in locked),
         "the paper-loop-strict runs record their policy lag")
    lag_runs = [r for r in locked if r["result"]["policy_lag_max"] > 0]
    if not lag_runs:
        reproduces = f"reproduces it in all {word(len(locked))} of its runs"
    else:
        top = max(r["result"]["policy_lag_max"] for r in lag_runs)
        which = ", ".join(f"seed {seed(r)}" for r in lag_runs)
        fixed = all(strict_session_start(D, r) < LAG_RACE_FIXED_UTC for r in lag_runs)
        reproduces = (f"reproduces it, apart from a maximum lag of {top} in {word(len(lag_runs))} of "
                      f"its {word(len(locked))} runs ({which}" +
                      ("; a race since fixed, see above)" if fixed else ")"))
    return [
        "## Limits and known gaps",
        "",
        f"- **One seed per run in the main table** (and one repeat of `fleet-code-advantage`, "
        f"{g(cfg(long_, 'run.max_seconds'))} s, which disagreed with the",
        f"  {g(cfg(code, 'run.max_seconds'))} s run).",
        "- **`paper-loop` is not strictly on-policy.** The actor runs ahead of the per-step "
        "learner:",
        "  - A2C's pacing bounds the actor by what the learner has *received* (plus "
        f"{slack} steps of slack",
        "    here), not by what it has trained on;",
        f"  - so {half} of the 1-step segments ({xl['segments_dropped']:,} of about "
        f"{about(xl['env_steps'])}) arrive while "
        f"{cfg(loop, 'learner.a2c.max_ready_batches')} are already waiting,",
        "    and are dropped as stale (counted in `segments_dropped`);",
        f"  - the mean policy lag is {f0(xl['policy_lag_mean_final'])} versions "
        f"({span([r['result']['policy_lag_mean_final'] for r in unlocked], f0)} in the "
        f"{date(window(S, [r['dir'] for r in unlocked])[0])} reruns above).",
        "",
        f"  The paper's loop has lag 0: `paper-loop-strict` (section above) {reproduces}.",
        "- **Greedy evaluation.** The paper's `test()` samples from the policy. The argmax of a "
        "stochastic",
        "  policy can oscillate. The 0 time-outs show that did not happen in the first three runs; "
        "the",
        f"  {code['result']['eval_timeouts']} and {long_['result']['eval_timeouts']} time-outs of "
        "the code-advantage runs may be that.",
        f"- **`fleet` segments.** About {pct(fleet_drop, 0)} of the fleet's segments were dropped as "
        "stale",
        f"  (`max_ready_batches = {cfg(fleet, 'learner.a2c.max_ready_batches')}`): A2C consumes "
        "fewer samples than two actors produce even with",
        "  on-policy pacing.",
    ]


WIDTH = 100
ITEM = re.compile(r"^(\s*)(- |\d+\. )?")
CODE = re.compile(r"`[^`]*`")


def rewrap(lines):
    """Re-wraps the report's paragraphs and list items to WIDTH columns, so the sections can write
    each as one string (or split anywhere). Blank lines, headings, tables, images and the HTML
    comment stay as they are; a line that starts a list item, or follows a blank line, starts a
    new paragraph, any other line continues the previous one."""
    out, cur, verbatim = [], None, False

    def flush():
        nonlocal cur
        if cur is not None:
            lead, marker, words = cur
            # Short code spans stay on one line (their spaces are protected while wrapping).
            text = CODE.sub(lambda m: m.group(0).replace(" ", "\0") if len(m.group(0)) <= 40
                            else m.group(0), " ".join(words))
            out.extend(l.replace("\0", " ") for l in textwrap.wrap(
                text, WIDTH, initial_indent=lead + marker, subsequent_indent=lead + " " * len(marker),
                break_long_words=False, break_on_hyphens=False))
            cur = None

    for line in "\n".join(lines).split("\n"):
        text = line.strip()
        if verbatim or text.startswith(("<!--", "#", "|", "![")) or not text:
            flush()
            out.append(line)
            verbatim = (verbatim or text.startswith("<!--")) and not text.endswith("-->")
            continue
        m = ITEM.match(line)
        if cur is None or m.group(2):
            flush()
            cur = (m.group(1), m.group(2) or "", [line[m.end():].strip()])
        else:
            cur[2].append(text)
    flush()
    return out


def render():
    D = {n: load_dir(n) for n in (MAIN, LONG, STRICT)}
    for d in D.values():
        check_table_md(d)
        check_eval(d)
        check_sessions(d)
    lines = []
    for section in (intro, summary, setup, runs_and_protocol, results, figures, evidence,
                    argument, why, strict, limits):
        lines += section(D)
    return "\n".join(rewrap(lines)) + "\n"


def main():
    check = "--check" in sys.argv[1:]
    try:
        text = render()
    except Stale as e:
        sys.exit(f"pointpairs-report: the data no longer support the report: {e}. Rerun or edit "
                 "scripts/pointpairs-report.py.")
    write_or_check(OUT, text, check, "scripts/pointpairs-report.py", ROOT)


if __name__ == "__main__":
    main()
