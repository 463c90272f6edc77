#!/usr/bin/env python3
#! Splits the collisions of `launcher eval` reports by what was hit.
"""Splits the collisions of `launcher eval` reports by what was hit.

Usage: scripts/collisions.py [--fov DEG] EVAL.json...

One line per report: success rate, collisions, time-outs, then the collisions with fixed things
and with movers, and of the mover hits those whose centre was outside the LiDAR's field of view
(|bearing| > FOV / 2, default 180: the LiDAR-spec study's forward half) and those in which the
mover closed in on the robot (closing speed > 0) rather than being driven into. The per-attempt
`hit` it reads is documented in docs/results/README.md.
"""
import argparse
import json
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fov", type=float, default=180.0, help="LiDAR field of view, degrees")
    ap.add_argument("reports", nargs="+")
    a = ap.parse_args()
    print("| report | success | collisions | time-outs | fixed | movers | movers outside the view | movers closing in |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for path in a.reports:
        try:
            d = json.load(open(path))
        except (OSError, ValueError) as e:
            print(f"collisions: {path}: {e}", file=sys.stderr)
            return 1
        hits = [t["hit"] for t in d.get("attempt_log", []) if t.get("end") == "collision"]
        if any(h is None for h in hits) or len(hits) != d["collisions"]:
            print(f"collisions: {path}: no `hit` per collision (written before evaluations said what was hit)",
                  file=sys.stderr)
            return 1
        movers = [h for h in hits if h["kind"] == "mover"]
        out = sum(abs(h["bearing_deg"]) > a.fov / 2 for h in movers)
        closing = sum(h["closing_speed"] > 0 for h in movers)
        print(f"| {path} | {d['success_rate']:.4f} | {d['collisions']} | {d['timeouts']} | "
              f"{len(hits) - len(movers)} | {len(movers)} | {out} | {closing} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
