"""Trains Stable-Baselines3's DQN on navfleet's LiDAR-spec study room with the paper's Table 3
settings, then evaluates the greedy policy with the study's 100-target protocol.

    pip install ./python stable-baselines3      # (pulls PyTorch; not needed for navfleet itself)
    python python/examples/sb3_dqn.py --steps 180000 --lidar A1

Table 3 (LiDAR-spec study): 3 hidden layers of 256 ReLU units, Adam with learning rate 1e-4,
replay buffer 1e6, batch 256, gamma 0.99, target update every 512 env steps (SB3 counts
`target_update_interval` in env steps), train_freq 4, SB3's exploration defaults (1 -> 0.05 over
10% of training). learning_starts is 100 (SB3 >= 2.3's default).
"""

import argparse
import time

import navfleet


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=180_000)
    p.add_argument("--lidar", default="A1")
    p.add_argument("--world", default="train_room")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--eval-targets", type=int, default=100)
    a = p.parse_args()

    from stable_baselines3 import DQN

    env = navfleet.make(world=a.world, lidar=a.lidar)
    model = DQN(
        "MlpPolicy",
        env,
        learning_rate=1e-4,
        buffer_size=1_000_000,
        learning_starts=100,
        batch_size=256,
        gamma=0.99,
        train_freq=4,
        target_update_interval=512,
        policy_kwargs={"net_arch": [256, 256, 256]},
        seed=a.seed,
        verbose=0,
        device="cpu",
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=a.steps)
    secs = time.perf_counter() - t0
    print(f"trained {a.steps} env steps in {secs:.1f} s ({a.steps / secs:.0f} env steps/s)")

    def greedy(obs):
        action, _ = model.predict(obs, deterministic=True)
        return int(action)

    rep = navfleet.evaluate(greedy, world=a.world, lidar=a.lidar, targets=a.eval_targets)
    print(f"greedy evaluation ({a.world}, {a.lidar}): success_rate={rep['success_rate']:.3f} "
          f"total_score={rep['total_score']:.1f} collisions={rep['collisions']} "
          f"timeouts={rep['timeouts']} reached={rep['targets_reached']}/{rep['attempts']}")


if __name__ == "__main__":
    main()
