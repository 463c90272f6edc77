#!/usr/bin/env python3
#! Learning curves of several runs side by side (both curves shown when a faster
#! setting is adopted): for each group of run directories (NAME=DIR[,DIR...]) it draws the mean
#! training episode length (the launcher's throughput.jsonl `ep_len`, over the last 100 episodes)
#! and the greedy evaluation's success rate (evals.jsonl) against env steps, one line per run,
#! one colour per group, into an SVG, and prints a markdown table of both at fixed env steps.
#! Python standard library only.
#!
#! Usage: scripts/compare-curves.py OUT.svg NAME=DIR[,DIR...] NAME=DIR[,DIR...] ...
#! CURVES_X=time puts seconds from launch on the x axis instead of env steps.
import json
import os
import sys

BY_TIME = os.environ.get("CURVES_X") == "time"
X_NAME = "seconds from launch" if BY_TIME else "env steps"

COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"]
W, H, M = 460, 300, 50  # one panel's size and margin, px


def lines(path):
    try:
        with open(path) as f:
            return [json.loads(l) for l in f if l.strip()]
    except OSError:
        return []


def curves(run):
    """(ep_len points, eval points) as (env_steps, value) lists."""
    xt, xe = ("time_s", "time_s") if BY_TIME else ("actor_env_steps", "env_steps")
    ep = [(r[xt], r["ep_len"]) for r in lines(f"{run}/throughput.jsonl")
          if r.get("ep_len") is not None and r.get("actor_env_steps")]
    ev = [(r[xe], r["success_rate"]) for r in lines(f"{run}/evals.jsonl")]
    return ep, ev


def at(points, x):
    """The last value at or before env step x (None before the first point)."""
    v = None
    for px, py in points:
        if px <= x:
            v = py
    return v


def panel(ox, title, series, y_max, y_label, x_max):
    out = [f'<g transform="translate({ox},0)">',
           f'<text x="{W / 2}" y="18" text-anchor="middle" font-size="13">{title}</text>',
           f'<line x1="{M}" y1="{H - M}" x2="{W - 10}" y2="{H - M}" stroke="black"/>',
           f'<line x1="{M}" y1="30" x2="{M}" y2="{H - M}" stroke="black"/>',
           f'<text x="{W / 2}" y="{H - 12}" text-anchor="middle" font-size="11">{X_NAME}</text>',
           f'<text x="12" y="{H / 2}" font-size="11" transform="rotate(-90 12 {H / 2})" '
           f'text-anchor="middle">{y_label}</text>']
    for i in range(5):
        xv = x_max * i / 4
        x = M + (W - 10 - M) * i / 4
        tick = f"{xv:.0f} s" if BY_TIME else f"{xv / 1000:.0f}k"
        out.append(f'<text x="{x}" y="{H - M + 14}" text-anchor="middle" font-size="10">{tick}</text>')
        yv = y_max * i / 4
        y = H - M - (H - M - 30) * i / 4
        out.append(f'<text x="{M - 4}" y="{y + 3}" text-anchor="end" font-size="10">{yv:g}</text>')
    for colour, pts in series:
        if not pts:
            continue
        path = " ".join(f"{M + (W - 10 - M) * min(px, x_max) / x_max:.1f},"
                        f"{H - M - (H - M - 30) * min(py, y_max) / y_max:.1f}" for px, py in pts)
        out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.3" '
                   f'stroke-opacity="0.8" points="{path}"/>')
    out.append("</g>")
    return out


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: scripts/compare-curves.py OUT.svg NAME=DIR[,DIR...] ...")
    out_path, groups = sys.argv[1], []
    for arg in sys.argv[2:]:
        name, _, dirs = arg.partition("=")
        if not dirs:
            sys.exit(f"compare-curves.py: '{arg}' is not NAME=DIR[,DIR...]")
        groups.append((name, [curves(d) for d in dirs.split(",")], dirs.split(",")))
    x_max = max((p[0] for _, runs, _ in groups for ep, ev in runs for p in ep + ev), default=1)
    ep_series = [(COLOURS[g % len(COLOURS)], ep) for g, (_, runs, _) in enumerate(groups) for ep, _ in runs]
    ev_series = [(COLOURS[g % len(COLOURS)], ev) for g, (_, runs, _) in enumerate(groups) for _, ev in runs]
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{2 * W}" height="{H + 20 * len(groups)}" '
           f'font-family="sans-serif"><rect width="100%" height="100%" fill="white"/>']
    svg += panel(0, "mean training episode length (last 100 episodes)", ep_series, 500, "steps", x_max)
    svg += panel(W, "greedy evaluation success (100 targets)", ev_series, 1.0, "success rate", x_max)
    for g, (name, runs, _) in enumerate(groups):
        y = H + 14 + 20 * g
        svg.append(f'<rect x="{M}" y="{y - 9}" width="14" height="4" fill="{COLOURS[g % len(COLOURS)]}"/>')
        svg.append(f'<text x="{M + 20}" y="{y - 3}" font-size="11">{name} ({len(runs)} runs)</text>')
    svg.append("</svg>")
    with open(out_path, "w") as f:
        f.write("\n".join(svg) + "\n")
    marks = ([2, 4, 6, 8, 10, 15, 20, 30, 40] if BY_TIME
             else [20_000, 40_000, 60_000, 80_000, 100_000, 140_000, 180_000])
    print("| group | " + " | ".join(f"{m} s" if BY_TIME else f"{m // 1000}k" for m in marks) + " |")
    print("|---|" + "---:|" * len(marks))
    for name, runs, _ in groups:
        def cell(m):
            ep = [at(e, m) for e, _ in runs]
            ev = [at(v, m) for _, v in runs]
            ep_s = "/".join("-" if v is None else f"{v:.0f}" for v in ep)
            ev_s = "/".join("-" if v is None else f"{v:.2f}" for v in ev)
            return f"{ep_s}; {ev_s}"
        print(f"| {name} | " + " | ".join(cell(m) for m in marks) + " |")
    print(f"\n(each cell: episode length per run; evaluation success per run, the latest at or before "
          f"that {X_NAME}; '-' = none yet). SVG: {out_path}")


if __name__ == "__main__":
    main()
