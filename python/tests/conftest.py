"""Shared fixtures of the navfleet Python tests: the workspace root, the built binaries
(`NAVFLEET_BIN_DIR`, default target/debug, built by the README's test command), and running
the real launcher under a watchdog that kills its whole process group and fails the test
instead of hanging."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def bin_dir() -> Path:
    d = Path(os.environ.get("NAVFLEET_BIN_DIR", ROOT / "target" / "debug"))
    for b in ("launcher", "sim-bench"):
        if not (d / b).is_file():
            pytest.fail(f"{d / b} is missing: build the workspace's binaries first "
                        "(`cargo build --workspace --bins`, as scripts/test.sh does) "
                        "or set NAVFLEET_BIN_DIR")
    return d


class Watchdog:
    """A child process group that is killed (and the test failed) if it outlives `timeout`."""

    def __init__(self, args: list[str], timeout: float, **kw):
        self.args = args
        self.timeout = timeout
        self.proc = subprocess.Popen(args, start_new_session=True, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, **kw)

    def wait(self) -> tuple[int, str, str]:
        try:
            out, err = self.proc.communicate(timeout=self.timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            out, err = self.proc.communicate()
            pytest.fail(f"{self.args[0]} did not finish within {self.timeout} s: killed.\n"
                        f"stdout:\n{out[-2000:]}\nstderr:\n{err[-4000:]}")
        return self.proc.returncode, out, err

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.fixture
def launcher_cmd():
    """launcher_cmd(*args) -> the argv of the built launcher."""
    d = bin_dir()
    return lambda *a: [str(d / "launcher"), *map(str, a)]


# A small, fast training run (the launcher tests' FAST_TRAIN, tests/src/fixtures.rs).
FAST_TRAIN = [
    "--set", "learner.network.hidden=[32, 32]",
    "--set", "learner.dqn.batch_size=32",
    "--set", "learner.dqn.learning_starts=500",
    "--set", "learner.dqn.replay_capacity=20000",
    "--set", "actor.num_envs=4",
    "--set", "eval.interval_s=0",
    "--set", "run.target_success=0",
    "--set", "learner.metrics.interval_secs=0.5",
]


def assert_evaluate_matches_launcher_eval(run_dir, launcher, out_dir, targets, max_attempts):
    """Runs `launcher eval` on `run_dir`'s policy and `navfleet.evaluate` with its `Policy.act`
    under the same options: every report field must agree (the score within 1e-9). Returns the
    loaded policy."""
    import json

    import navfleet

    w = Watchdog(launcher("eval", "--checkpoint", run_dir, "--targets", targets,
                          "--max-attempts", max_attempts, "--out", out_dir, "--no-trajectory"),
                 timeout=120)
    code, _, err = w.wait()
    assert code == 0, err
    ref = json.loads((Path(out_dir) / "eval-train.json").read_text())
    pol = navfleet.Policy.load(str(run_dir))
    rep = navfleet.evaluate(pol.act, spec=pol.spec(), targets=targets, max_attempts=max_attempts)
    for k in ("seed", "attempts", "targets_reached", "collisions", "timeouts", "total_steps",
              "attempt_log", "options"):
        assert rep[k] == ref[k], k
    assert rep["total_score"] == pytest.approx(ref["total_score"], abs=1e-9)
    return pol
