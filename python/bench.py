"""Python-side env steps per second of navfleet's envs (docs/benchmarks.md, "Python"):
`make` stepped by a Python loop (one env) and `make_vec` (64 envs, one Rust call per step),
with uniformly random actions drawn in advance, medians over repeats.

    python python/bench.py --steps 200000 --repeats 5
"""

import argparse
import statistics
import time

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


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    rng = np.random.default_rng(0)
    print("| case | make (1 env, Python loop) | make_vec (64 envs) |")
    print("|---|---:|---:|")
    for world, lidar in CASES:
        bench_single(world, lidar, a.steps // 10, rng)  # warm-up
        s = [bench_single(world, lidar, a.steps, rng) for _ in range(a.repeats)]
        v = [bench_vec(world, lidar, a.steps, rng) for _ in range(a.repeats)]
        name = world + (f" + {lidar}" if lidar else "")
        print(f"| {name} | {statistics.median(s):,.0f} | {statistics.median(v):,.0f} |",
              flush=True)


if __name__ == "__main__":
    main()
