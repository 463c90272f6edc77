#!/usr/bin/env python3
#! Keeps the learning curves of a LiDAR-study sweep small enough to commit (Fig. 3 redrawn
#! for each regime needs the curves after the run directories are gone): for every finished cell
#! of SWEEP_DIR, the launcher's once-a-second samples (env steps, seconds, mean length and return
#! of the last 100 training episodes) and the periodic greedy evaluations (env steps, success,
#! greedy training-rule episode length when recorded), one JSON line per cell, into
#! OUT_DIR/curves.jsonl. Python standard library only.
#!
#! Usage: scripts/lidar-curves.py SWEEP_DIR OUT_DIR
import json
import os
import sys


def lines(path):
    try:
        with open(path) as f:
            return [json.loads(l) for l in f if l.strip()]
    except OSError:
        return []


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: scripts/lidar-curves.py SWEEP_DIR OUT_DIR")
    sweep_dir, out = sys.argv[1:]
    sweep = json.load(open(os.path.join(sweep_dir, "sweep.json")))
    points = {p["name"]: p for p in sweep["points"]}
    rows = []
    for c in sweep["cells"]:
        if c["status"] != "done":
            continue
        run = os.path.join(sweep_dir, c["run_dir"])
        t = [d for d in lines(os.path.join(run, "throughput.jsonl")) if d.get("ep_len") is not None]
        e = lines(os.path.join(run, "evals.jsonl"))
        rows.append({
            "spec": points[c["point"]]["values"]["env"],
            "seed": c["seed"],
            "train": {
                "env_steps": [d["actor_env_steps"] for d in t],
                "time_s": [round(d["time_s"], 1) for d in t],
                "ep_len": [round(d["ep_len"], 2) for d in t],
                "ep_return": [round(d["ep_return"], 1) for d in t],
            },
            "evals": {
                "env_steps": [d["env_steps"] for d in e],
                "success_rate": [d["success_rate"] for d in e],
                "greedy_ep_len": [d.get("greedy_ep_len") for d in e],
            },
        })
    tmp = os.path.join(out, "curves.jsonl.tmp")
    with open(tmp, "w") as f:
        f.writelines(json.dumps(r, separators=(",", ":")) + "\n" for r in rows)
    os.replace(tmp, os.path.join(out, "curves.jsonl"))
    print(f"{len(rows)} cells -> {out}/curves.jsonl")


if __name__ == "__main__":
    main()
