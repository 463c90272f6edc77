"""navfleet.evaluate: the LiDAR-spec study's protocol with Python callables; the report's
bookkeeping, errors raised by the policy, and bad arguments."""

import numpy as np
import pytest

import navfleet


def test_trivial_policy_report_is_consistent():
    calls = []

    def straight(obs):
        calls.append(obs.shape)
        return 2  # angular speed 0: drive straight ahead

    rep = navfleet.evaluate(straight, world="train_room", targets=3, max_steps_per_target=100,
                            max_attempts=40, seed=5)
    assert rep["attempts"] == len(rep["attempt_log"])
    ends = [a["end"] for a in rep["attempt_log"]]
    assert rep["targets_reached"] == ends.count("reached")
    assert rep["collisions"] == ends.count("collision")
    assert rep["timeouts"] == ends.count("timeout")
    assert rep["success_rate"] == pytest.approx(rep["targets_reached"] / rep["attempts"])
    assert rep["total_score"] == pytest.approx(sum(a["score"] for a in rep["attempt_log"]))
    assert rep["total_steps"] == sum(a["steps"] for a in rep["attempt_log"]) == len(calls)
    assert rep["completed"] == (rep["targets_reached"] == 3)
    assert rep["seed"] == 5 and rep["options"]["targets"] == 3
    assert calls[0] == (4,)


def test_same_seed_same_report_and_a_policy_that_reaches_everything():
    # With a reach distance covering the room every step reaches a target.
    kw = dict(world="train_room", set=["env.episode.reach_distance=20.0"], targets=10, seed=1)
    a = navfleet.evaluate(lambda o: 0, **kw)
    b = navfleet.evaluate(lambda o: np.int64(0), **kw)
    assert a == b
    assert a["success_rate"] == 1.0 and a["targets_reached"] == 10 and a["completed"]


def test_policy_errors_propagate_and_stop_the_evaluation():
    n = []

    def broken(obs):
        n.append(1)
        if len(n) == 5:
            raise KeyError("boom")
        return 1

    with pytest.raises(KeyError, match="boom"):
        navfleet.evaluate(broken, targets=100)
    assert len(n) == 5
    with pytest.raises(ValueError, match="action 7"):
        navfleet.evaluate(lambda o: 7)
    with pytest.raises(TypeError):
        navfleet.evaluate(lambda o: "left")
    with pytest.raises(ValueError, match="targets must be >= 1"):
        navfleet.evaluate(lambda o: 0, targets=0)
