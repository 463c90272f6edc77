"""A continuous (Gaussian) PPO policy from a short real run: `Policy.forward` gives its means,
log-std and value, `Policy.act` its greedy command inside the robot's box (which the continuous
env takes), and `navfleet.evaluate` with it reproduces `launcher eval`'s report exactly."""

import numpy as np
import pytest

import navfleet
from conftest import Watchdog, assert_evaluate_matches_launcher_eval

# PPO over the differential drive's (v, w) box, small and fast.
CONTINUOUS = [
    "--set", "learner.algo=\"ppo\"",
    "--set", "learner.ppo.actions=\"continuous\"",
    "--set", "env.robot.model={kind=\"diff_drive\", max_linear=1.0, max_angular=2.0}",
    "--set", "learner.network.hidden=[32, 32]",
    "--set", "actor.num_envs=4",
    "--set", "eval.interval_s=0",
    "--set", "run.target_success=0",
    "--set", "run.max_seconds=6",
    "--set", "learner.checkpoint.interval_secs=2",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from conftest import bin_dir

    tmp = tmp_path_factory.mktemp("continuous")
    d = tmp / "run"
    w = Watchdog([str(bin_dir() / "launcher"), "train", "--actors", "1", "--run-dir", str(d),
                  *CONTINUOUS], timeout=120, cwd=tmp)
    code, _, err = w.wait()
    assert code == 0, f"launcher failed ({code}):\n{err[-3000:]}"
    return d


def test_forward_and_act_of_a_continuous_policy(run_dir):
    pol = navfleet.Policy.load(str(run_dir))
    assert pol.continuous and pol.num_actions == 2
    obs = np.random.default_rng(0).normal(size=(8, pol.obs_dim)).astype(np.float32)
    out = pol.forward(obs)
    assert set(out) == {"mean", "log_std", "value"}
    assert out["mean"].shape == (8, 2) and out["value"].shape == (8, 1)
    assert out["log_std"].shape == (2,) and np.isfinite(out["log_std"]).all()
    # The greedy command is the mean clipped to the unit box and scaled by (1 m/s, 2 rad/s)
    # (`act` runs the single-sample kernel, `forward` the batched one: equal within rounding).
    box = np.array([1.0, 2.0])
    for i in range(8):
        cmd = pol.act(obs[i])
        assert cmd.dtype == np.float64 and cmd.shape == (2,)
        np.testing.assert_allclose(cmd, np.clip(out["mean"][i], -1, 1) * box, atol=1e-5)
    # The continuous env of the run's spec takes it.
    env = navfleet.make(spec=pol.spec(), continuous=True)
    o, _ = env.reset(seed=1)
    for _ in range(5):
        o, r, terminated, truncated, _ = env.step(pol.act(o))
        assert np.isfinite(r)
        if terminated or truncated:
            o, _ = env.reset()


def test_evaluate_with_a_continuous_policy_matches_launcher_eval(run_dir, launcher_cmd, tmp_path):
    pol = assert_evaluate_matches_launcher_eval(run_dir, launcher_cmd, tmp_path, 3, 12)
    # A command outside the box stops the evaluation with the env's error.
    with pytest.raises(ValueError, match="outside the box"):
        navfleet.evaluate(lambda o: (5.0, 0.0), spec=pol.spec(), targets=1)
