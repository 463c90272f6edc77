"""Python-side env steps per second of navfleet's envs (docs/benchmarks.md, "Python"):
`make` stepped by a Python loop (one env) and `make_vec` (64 envs, one Rust call per step),
with uniformly random actions drawn in advance, medians over repeats. With `--sim-bench PATH`
(target/release/sim-bench) each Python figure is interleaved with the Rust figure for the same
world and env count, so their ratio is measured under the same machine load.

    python python/bench.py --steps 200000 --repeats 5 --sim-bench target/release/sim-bench
"""

import argparse
import re
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

import navfleet

CASES = [("train_room", "A1"), ("dynamic_room", "A3"), ("random_000", None)]


def bench_single(world, lidar, steps, rng):
    env = navfleet.make(world=world, lidar=lidar)
    env.reset(seed=1)
    n = env.action_space.n
    acts = rng.integers(0, n, size=steps).tolist()
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def bench_vec(world, lidar, steps, rng, k=64):
    v = navfleet.make_vec(world=world, lidar=lidar, num_envs=k)
    v.reset(seed=1)
    iters = max(1, steps // k)
    acts = rng.integers(0, v.single_action_space.n, size=(iters, k))
    t0 = time.perf_counter()
    for a in acts:
        v.step(a)
    return iters * k / (time.perf_counter() - t0)


ROOT = Path(__file__).resolve().parents[1]


def bench_rust(sim_bench, world, lidar, steps, envs):
    args = [sim_bench, "--config", str(ROOT / "configs" / "worlds" / f"{world}.toml"),
            "--steps", str(steps), "--repeats", "1", "--envs", str(envs)]
    if lidar:
        args += ["--config", str(ROOT / "configs" / "lidar" / f"{lidar}.toml")]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return float(re.search(r"median (\d+) steps/s", out).group(1))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--sim-bench", help="sim-bench binary: interleave the Rust figures")
    a = p.parse_args()
    rng = np.random.default_rng(0)
    if not a.sim_bench:
        print("| case | make (1 env, Python loop) | make_vec (64 envs) |")
        print("|---|---:|---:|")
    else:
        print("| case | make (1 env) | Rust Env | ratio | make_vec (64) | Rust VecEnv (64) | ratio |")
        print("|---|---:|---:|---:|---:|---:|---:|")
    for world, lidar in CASES:
        bench_single(world, lidar, a.steps // 10, rng)  # warm-up
        s, v, rs, rv = [], [], [], []
        for _ in range(a.repeats):
            s.append(bench_single(world, lidar, a.steps, rng))
            if a.sim_bench:
                rs.append(bench_rust(a.sim_bench, world, lidar, a.steps, 1))
            v.append(bench_vec(world, lidar, a.steps, rng))
            if a.sim_bench:
                rv.append(bench_rust(a.sim_bench, world, lidar, a.steps, 64))
        name = world + (f" + {lidar}" if lidar else "")
        m = statistics.median
        if not a.sim_bench:
            print(f"| {name} | {m(s):,.0f} | {m(v):,.0f} |", flush=True)
        else:
            r1 = m([x / y for x, y in zip(s, rs)])
            r2 = m([x / y for x, y in zip(v, rv)])
            print(f"| {name} | {m(s):,.0f} | {m(rs):,.0f} | {r1:.2f} | {m(v):,.0f} | "
                  f"{m(rv):,.0f} | {r2:.2f} |", flush=True)


if __name__ == "__main__":
    main()
