"""Prints a live navfleet run's counters once a second (like `launcher stats`), from Python.

    python python/examples/monitor.py runs/default-20261217-101500

Counters are read over iceoryx2 through navfleet's protocol crate (unverified: display only).
Stops when the run ends (no process has published for 5 polls) or on Ctrl-C.
"""

import sys
import time

import navfleet


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit(f"usage: {sys.argv[0]} RUN_DIR")
    try:
        watch(sys.argv[1])
    except KeyboardInterrupt:
        pass


def watch(run_dir: str) -> None:
    with navfleet.Run(run_dir) as run:
        prev = {}
        idle = 0
        while True:
            recs = run.counters()
            if not recs:
                # A run that is still starting has no records yet either (and a resumed run
                # keeps its previous launch's summary.json): wait 5 polls before calling it over.
                idle += 1
                if idle >= 5:
                    print("no process of the run is publishing: it has ended")
                    return
            else:
                idle = 0
            now = time.time()
            for c in recs:
                key = (c["role"], c["id"])
                p = prev.get(key)
                rate = ""
                if p and c["unix_s"] > p["unix_s"]:
                    dt = c["unix_s"] - p["unix_s"]
                    rate = f"{(c['env_steps'] - p['env_steps']) / dt:>10.0f} steps/s"
                    if c["role"] == "learner":
                        rate += f" {(c['updates'] - p['updates']) / dt:>7.0f} updates/s"
                print(f"{c['role']:>8} {c['id']:>3} pid {c['pid']:>7}  env_steps "
                      f"{c['env_steps']:>11,}  weights v{c['weight_version']:<7} {rate}")
                prev[key] = c
            print(f"-- {time.strftime('%H:%M:%S', time.localtime(now))}")
            time.sleep(1.0)


if __name__ == "__main__":
    main()
