#!/usr/bin/env python3
#! Side by side with the field's standard (docs/benchmarks.md, "PPO beside Stable-Baselines3"):
#! SB3's PPO on `navfleet.make` against navfleet's own PPO (`launcher --actors 2`, learner.algo =
#! "ppo") on the same world with the same settings, each until the same greedy success level.
#!
#!   PY=$(bash scripts/bootstrap-sb3.sh)   # a venv with torch (CPU) and stable-baselines3
#!   VIRTUAL_ENV="$(dirname "$(dirname "$PY")")" "$(dirname "$PY")/maturin" develop --release -m python/Cargo.toml
#!   "$PY" scripts/sb3-compare.py OUT [--seeds 1,2,3] [--level 0.9] [--max-seconds 600]
#!
#! World: the LiDAR-spec study's training room with LiDAR A1 (navfleet's default env). Settings
#! shared by both: separate policy and value MLPs of 3 x 256 ReLU (SB3's MlpPolicy shape; navfleet
#! `learner.network.hidden = []`, `head_hidden = [256, 256, 256]`), lr 3e-4, gamma 0.99, GAE 0.95,
#! clip 0.2, 4 epochs of 256-sample minibatches over 1,024-step rollouts (SB3: 8 envs x 128
#! steps; navfleet: 32 segments of 32 steps), entropy 0, value coefficient 0.5, gradient clip 0.5,
#! rewards times 0.01. Success: the LiDAR-spec protocol's greedy success over 100 targets
#! (`navfleet.evaluate` for SB3, the learner's periodic evaluation for navfleet), checked every
#! 10,000 env steps for SB3 (the evaluation's own time is not counted) and every 1.5 s for
#! navfleet. Prints one markdown row per run and writes OUT/sb3-compare.jsonl.
import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), ".."))


def sb3_run(seed, level, max_seconds, max_steps):
    import gymnasium
    import numpy as np
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    import navfleet

    torch.set_num_threads(2)

    def make():
        env = navfleet.make(world="train_room", lidar="A1")
        return gymnasium.wrappers.TransformReward(env, lambda r: 0.01 * r)

    venv = make_vec_env(make, n_envs=8, seed=seed)
    model = PPO("MlpPolicy", venv, learning_rate=3e-4, n_steps=128, batch_size=256, n_epochs=4,
                gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
                max_grad_norm=0.5, seed=seed, device="cpu",
                policy_kwargs=dict(net_arch=dict(pi=[256, 256, 256], vf=[256, 256, 256])))

    class Until(BaseCallback):
        def __init__(self):
            super().__init__()
            self.eval_s, self.next, self.t0 = 0.0, 10_000, time.monotonic()
            self.best, self.reached = 0.0, None

        def _on_step(self):
            if self.num_timesteps < self.next:
                return True
            self.next += 10_000
            t = time.monotonic()
            rep = navfleet.evaluate(lambda o: int(model.predict(o, deterministic=True)[0]),
                                    world="train_room", lidar="A1", max_attempts=2000)
            self.eval_s += time.monotonic() - t
            self.best = max(self.best, rep["success_rate"])
            train_s = time.monotonic() - self.t0 - self.eval_s
            if rep["success_rate"] >= level:
                self.reached = (train_s, self.num_timesteps)
                return False
            return train_s < max_seconds

    cb = Until()
    model.learn(total_timesteps=max_steps, callback=cb)
    train_s = time.monotonic() - cb.t0 - cb.eval_s
    return {"agent": "sb3-ppo", "seed": seed, "reached": cb.reached is not None,
            "seconds": cb.reached[0] if cb.reached else train_s,
            "env_steps": cb.reached[1] if cb.reached else cb.num_timesteps, "best": cb.best}


def navfleet_run(out, seed, level, max_seconds):
    d = os.path.join(out, f"navfleet-ppo-s{seed}")
    subprocess.run(["rm", "-rf", d], check=True)
    sets = ['learner.algo="ppo"', "learner.network.hidden=[]",
            "learner.network.head_hidden=[256,256,256]", "learner.ppo.entropy_coef=0.0",
            "learner.ppo.reward_scale=0.01", f"run.target_success={level}",
            "run.target_episode_len=0", f"run.max_seconds={max_seconds}", f"run.seed={seed}"]
    cmd = [os.path.join(ROOT, "target/release/launcher"), "--actors", "2", "--run-dir", d]
    for s in sets:
        cmd += ["--set", s]
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    summary = json.load(open(os.path.join(d, "summary.json")))
    reason = summary.get("reason", "")
    evals = [json.loads(l) for l in open(os.path.join(d, "evals.jsonl")) if l.strip()]
    best = max((e["success_rate"] for e in evals), default=0.0)
    if reason.startswith("target reached"):
        t = json.load(open(os.path.join(d, "target.json")))
        secs = float(reason.rsplit("after ", 1)[1].split(" s")[0])
        return {"agent": "navfleet-ppo", "seed": seed, "reached": True, "seconds": secs,
                "env_steps": t["env_steps"], "best": best}
    return {"agent": "navfleet-ppo", "seed": seed, "reached": False,
            "seconds": summary.get("elapsed_s"), "env_steps": evals[-1]["env_steps"] if evals else 0,
            "best": best}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--level", type=float, default=0.9)
    ap.add_argument("--max-seconds", type=float, default=600.0)
    ap.add_argument("--max-steps", type=int, default=3_000_000)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    print(f"# PPO beside SB3, {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}, "
          f"{os.cpu_count()} cores, greedy success >= {a.level}")
    print("| agent | seed | reached | training seconds | env steps | best success |")
    print("|---|---:|---|---:|---:|---:|")
    with open(os.path.join(a.out, "sb3-compare.jsonl"), "a") as f:
        for seed in [int(s) for s in a.seeds.split(",")]:
            for run in (lambda: navfleet_run(a.out, seed, a.level, a.max_seconds),
                        lambda: sb3_run(seed, a.level, a.max_seconds, a.max_steps)):
                r = run()
                f.write(json.dumps(r) + "\n")
                f.flush()
                print(f"| {r['agent']} | {seed} | {'yes' if r['reached'] else 'no'} | "
                      f"{r['seconds']:.1f} | {r['env_steps']:,} | {r['best']:.2f} |", flush=True)


if __name__ == "__main__":
    sys.exit(main())
