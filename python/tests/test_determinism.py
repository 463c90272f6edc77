"""Same seed, same trajectory as the Rust Env: `sim-bench --trace` writes the trajectory of
`navfleet_core::sim::Env::new(cfg, seed)` under seeded random actions; the Python env replays
the actions and must match every observation, reward and flag bit for bit."""

import json
import subprocess

import numpy as np
import pytest

import navfleet
from conftest import ROOT, bin_dir

CASES = [
    ("train_room", "A1", 42),
    ("dynamic_room", "A3", 7),
    ("random_000", None, 3),
]


def f32(values):
    return np.array(values, dtype=np.float64).astype(np.float32)


@pytest.mark.parametrize("world,lidar,seed", CASES)
def test_python_env_replays_the_rust_trajectory(tmp_path, world, lidar, seed):
    files = [ROOT / "configs" / "worlds" / f"{world}.toml"]
    if lidar:
        files.append(ROOT / "configs" / "lidar" / f"{lidar}.toml")
    out = tmp_path / "trace.jsonl"
    args = [str(bin_dir() / "sim-bench"), "--trace", str(out), "--seed", str(seed),
            "--steps", "3000"]
    for f in files:
        args += ["--config", str(f)]
    subprocess.run(args, check=True, timeout=120, capture_output=True)
    lines = [json.loads(l) for l in out.read_text().splitlines()]
    env = navfleet.make(world=world, lidar=lidar)
    obs, _ = env.reset(seed=seed)
    np.testing.assert_array_equal(obs, f32(lines[0]["obs"]))
    episodes = 0
    for n, rec in enumerate(lines[1:], 1):
        obs, r, term, trunc, info = env.step(rec["action"])
        np.testing.assert_array_equal(obs, f32(rec["obs"]), err_msg=f"step {n}")
        assert np.float32(r) == np.float32(rec["reward"]), f"step {n}"
        assert (term, trunc, info["reached"]) == (rec["terminated"], rec["truncated"],
                                                  rec["reached"]), f"step {n}"
        if term or trunc:
            obs, _ = env.reset()
            np.testing.assert_array_equal(obs, f32(rec["reset_obs"]), err_msg=f"reset {n}")
            episodes += 1
    assert episodes >= 3, "the trace should cover several episodes"


def test_a_different_seed_gives_a_different_trajectory():
    a, _ = navfleet.make().reset(seed=1)
    b, _ = navfleet.make().reset(seed=2)
    assert not np.array_equal(a, b)
