#!/usr/bin/env python3
#! The LiDAR-spec study's Fig. 3 and Fig. 5 redrawn from committed data files,
#! as SVG with Python's standard library only:
#! - fig3.svg: mean training episode length (last 100 episodes) against env steps, one row of
#!   panels per regime and one panel per approach (A, B, C), one line per spec (mean over the seeds' curves.jsonl, from
#!   scripts/lidar-curves.py), with the greedy training-rule episodes' mean length at each
#!   evaluation as dots when recorded (eval.greedy_episodes);
#! - fig5.svg: success rate and total score (`reset`) in the training room per spec, one bar per
#!   regime (mean over that regime's seeds' results.jsonl).
#!
#! Usage: scripts/lidar-figs.py OUT_DIR NAME=SEED_DIR[,SEED_DIR...][:CURVE_DIR[,...]] [NAME=...]
#!   (fig3.svg has one row per regime whose curve directories, by default its seed directories,
#!   hold curves.jsonl; CURVE_DIRs name a rerun that kept the curves its seed directories lack)
import json
import os
import sys

SPECS = ["A1", "A2", "A3", "A4", "A5", "B1", "B2", "B3", "B4", "B5", "C2", "C3", "C4", "C5"]
COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"]
W, H, M = 420, 300, 50


def read_jsonl(path):
    try:
        with open(path) as f:
            return [json.loads(l) for l in f if l.strip()]
    except OSError:
        return []


def mean_curve(curves, grid):
    """Mean over curves [(xs, ys)] of the last value at or before each grid x (None if no curve has one)."""
    out = []
    for x in grid:
        vals = []
        for xs, ys in curves:
            v = None
            for px, py in zip(xs, ys):
                if px > x:
                    break
                v = py
            if v is not None:
                vals.append(v)
        out.append(sum(vals) / len(vals) if len(vals) == len(curves) and vals else None)
    return out


def axes(ox, oy, title, x_label, y_label, x_ticks, y_max, y_ticks=4, width=W):
    out = [f'<g transform="translate({ox},{oy})">',
           f'<text x="{width / 2}" y="18" text-anchor="middle" font-size="13">{title}</text>',
           f'<line x1="{M}" y1="{H - M}" x2="{width - 10}" y2="{H - M}" stroke="black"/>',
           f'<line x1="{M}" y1="30" x2="{M}" y2="{H - M}" stroke="black"/>',
           f'<text x="{width / 2}" y="{H - 12}" text-anchor="middle" font-size="11">{x_label}</text>',
           f'<text x="12" y="{H / 2}" font-size="11" transform="rotate(-90 12 {H / 2})" '
           f'text-anchor="middle">{y_label}</text>']
    for x, label in x_ticks:
        out.append(f'<text x="{x:.1f}" y="{H - M + 14}" text-anchor="middle" font-size="10">{label}</text>')
    for i in range(y_ticks + 1):
        yv = y_max * i / y_ticks
        y = H - M - (H - M - 30) * i / y_ticks
        out.append(f'<text x="{M - 4}" y="{y + 3}" text-anchor="end" font-size="10">{yv:g}</text>')
    return out


def fig3(out_path, regimes):
    """One row of three panels (approach A, B, C) per regime [(name, seed_dirs)], on one x scale."""
    rows_of = [(name, [r for d in dirs for r in read_jsonl(os.path.join(d, "curves.jsonl"))])
               for name, dirs in regimes]
    x_max = max((x for _, rows in rows_of for r in rows for x in r["train"]["env_steps"]), default=1)
    grid = [x_max * i / 200 for i in range(201)]
    sx = lambda x: M + (W - 10 - M) * min(x, x_max) / x_max
    sy = lambda y: H - M - (H - M - 30) * min(max(y, 0), 500) / 500
    row_h = H + 40
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{3 * W}" height="{len(rows_of) * row_h}" '
           f'font-family="sans-serif"><rect width="100%" height="100%" fill="white"/>']
    for i, (name, rows) in enumerate(rows_of):
        oy = i * row_h
        for k, approach in enumerate("ABC"):
            specs = [s for s in SPECS if s.startswith(approach)]
            ticks = [(sx(x_max * t / 4), f"{x_max * t / 4000:.0f}k") for t in range(5)]
            svg += axes(k * W, oy, f"approach {approach}: mean episode length ({name})", "env steps",
                        "steps", ticks, 500)
            for j, spec in enumerate(specs):
                colour = COLOURS[j % len(COLOURS)]
                mine = [r for r in rows if r["spec"] == spec]
                if not mine:
                    continue
                ys = mean_curve([(r["train"]["env_steps"], r["train"]["ep_len"]) for r in mine], grid)
                pts = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in zip(grid, ys) if y is not None)
                svg.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.4" points="{pts}"/>')
                for r in mine:
                    for x, g in zip(r["evals"]["env_steps"], r["evals"]["greedy_ep_len"]):
                        if g is not None:
                            svg.append(f'<circle cx="{sx(x):.1f}" cy="{sy(g):.1f}" r="1.6" '
                                       f'fill="{colour}" fill-opacity="0.6"/>')
                y = H + 8
                x = M + 70 * j
                svg.append(f'<rect x="{x}" y="{y - 5}" width="14" height="4" fill="{colour}"/>')
                svg.append(f'<text x="{x + 18}" y="{y}" font-size="11">{spec}</text>')
            svg.append("</g>")
        n_seeds = len({r["seed"] for r in rows})
        svg.append(f'<text x="{M}" y="{oy + H + 32}" font-size="11">{name}: lines: mean over '
                   f'{n_seeds} seed(s) of the last 100 training (epsilon-greedy) episodes; dots: mean '
                   'length of 20 greedy episodes under the training rules at each evaluation, per '
                   'seed</text>')
    svg.append("</svg>")
    with open(out_path, "w") as f:
        f.write("\n".join(svg) + "\n")


def fig5(out_path, regimes):
    means = []
    for name, dirs in regimes:
        rows = [r for d in dirs for r in read_jsonl(os.path.join(d, "results.jsonl")) if r["world"] == "train"]
        m = {}
        for spec in SPECS:
            mine = [r for r in rows if r["spec"] == spec]
            if mine:
                m[spec] = (sum(r["success_rate"] for r in mine) / len(mine),
                           sum(r["total_score"] for r in mine) / len(mine))
        means.append((name, len(dirs), m))
    wide = 2 * W
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{wide}" height="{2 * H + 30}" '
           f'font-family="sans-serif"><rect width="100%" height="100%" fill="white"/>']
    slot = (wide - 10 - M) / len(SPECS)
    bar = slot * 0.8 / len(means)
    score_max = max((v[1] for _, _, m in means for v in m.values()), default=1)
    score_max = 5000 * (int(score_max / 5000) + 1)
    for k, (title, idx, y_max, label) in enumerate([
            ("Fig. 5a: success rate, training room", 0, 1.0, "success rate"),
            ("Fig. 5b: total score (reset), training room", 1, score_max, "total score")]):
        oy = k * H
        ticks = [(M + slot * (i + 0.5), s) for i, s in enumerate(SPECS)]
        svg += axes(0, oy, title, "LiDAR spec", label, ticks, y_max, width=wide)
        for j, (name, _, m) in enumerate(means):
            for i, spec in enumerate(SPECS):
                if spec not in m:
                    continue
                v = m[spec][idx]
                h = (H - M - 30) * v / y_max
                x = M + slot * i + slot * 0.1 + bar * j
                svg.append(f'<rect x="{x:.1f}" y="{H - M - h:.1f}" width="{bar:.1f}" height="{h:.1f}" '
                           f'fill="{COLOURS[j % len(COLOURS)]}"/>')
        svg.append("</g>")
    for j, (name, n, _) in enumerate(means):
        x = M + 260 * j
        svg.append(f'<rect x="{x}" y="{2 * H + 8}" width="14" height="8" fill="{COLOURS[j % len(COLOURS)]}"/>')
        svg.append(f'<text x="{x + 18}" y="{2 * H + 16}" font-size="11">{name} (mean of {n} seed(s))</text>')
    svg.append("</svg>")
    with open(out_path, "w") as f:
        f.write("\n".join(svg) + "\n")


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: scripts/lidar-figs.py OUT_DIR NAME=SEED_DIR[,SEED_DIR...] ...")
    out = sys.argv[1]
    regimes = []
    for arg in sys.argv[2:]:
        name, _, dirs = arg.partition("=")
        if not dirs:
            sys.exit(f"lidar-figs.py: '{arg}' is not NAME=SEED_DIR[,SEED_DIR...]")
        regimes.append((name, dirs.split(",")))
    os.makedirs(out, exist_ok=True)
    # NAME=DIRS[:CURVE_DIRS]: the regime's results, and (when its own directories kept none)
    # where its learning curves are.
    with_curves, plain = [], []
    for name, dirs in regimes:
        head, _, curve_dirs = ",".join(dirs).partition(":")
        dirs, curve_dirs = head.split(","), (curve_dirs.split(",") if curve_dirs else head.split(","))
        plain.append((name, dirs))
        if all(os.path.exists(os.path.join(d, "curves.jsonl")) for d in curve_dirs):
            with_curves.append((name, curve_dirs))
    if with_curves:
        fig3(os.path.join(out, "fig3.svg"), with_curves)
    fig5(os.path.join(out, "fig5.svg"), plain)
    print(f"figures in {out}")


if __name__ == "__main__":
    main()
