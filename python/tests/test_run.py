"""navfleet.Run and navfleet.Policy on a short real run: live counters over iceoryx2 while it
trains (also from a fork child, which must be refused without harming the parent), the logs and
summary afterwards, the checkpoint's weights, and `navfleet.evaluate` with the checkpoint's
policy giving exactly `launcher eval`'s report."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import navfleet
from conftest import FAST_TRAIN, Watchdog, assert_evaluate_matches_launcher_eval


@pytest.fixture(scope="module")
def trained(tmp_path_factory, request):
    """Trains for ~12 s with one actor; yields (run_dir, live_observations)."""
    from conftest import bin_dir

    tmp = tmp_path_factory.mktemp("run")
    run_dir = tmp / "run"
    args = [str(bin_dir() / "launcher"), "train", "--actors", "1", "--run-dir", str(run_dir),
            *FAST_TRAIN, "--set", "run.max_seconds=12",
            "--set", "learner.checkpoint.interval_secs=2"]
    w = Watchdog(args, timeout=120, cwd=tmp)
    live = {}
    try:
        deadline = time.monotonic() + 60
        while not (run_dir / "run.json").is_file():
            assert w.proc.poll() is None, w.proc.communicate()
            assert time.monotonic() < deadline, "the launcher wrote no run.json in 60 s"
            time.sleep(0.1)
        with navfleet.Run(run_dir) as run:
            recs = []
            while time.monotonic() < deadline:
                recs = run.counters()
                roles = {c["role"] for c in recs}
                if {"learner", "actor"} <= roles and any(
                        c["role"] == "actor" and c["env_steps"] > 0 for c in recs):
                    break
                time.sleep(0.2)
            live["records"] = recs
            # A fork child must be refused, and its exit must not tear down the parent's reader.
            beat = max(c["heartbeat"] for c in recs if c["role"] == "learner")
            pid = os.fork()
            if pid == 0:
                code = 3
                try:
                    try:
                        run.counters()
                        code = 1
                    except RuntimeError as e:
                        code = 0 if "fork child" in str(e) else 2
                    # What a child's normal exit does to the reader (its Drop): must leak the
                    # inherited iceoryx2 ports, never delete the parent's resources.
                    run.close()
                except BaseException:
                    code = 4
                finally:
                    os._exit(code)
            child_deadline = time.monotonic() + 30
            while True:
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    break
                if time.monotonic() > child_deadline:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    pytest.fail("the fork child did not exit within 30 s")
                time.sleep(0.05)
            live["child_status"] = os.waitstatus_to_exitcode(status)
            # The parent's reader still receives *new* records (a cached one would not do).
            newer, until = [], time.monotonic() + 10
            while not newer and time.monotonic() < until:
                newer = [c for c in run.counters()
                         if c["role"] == "learner" and c["heartbeat"] > beat]
                time.sleep(0.1)
            live["after_fork"] = newer
            code, out, err = w.wait()
            assert code == 0, f"launcher failed ({code}):\n{err[-3000:]}"
            # The same reader after every process has exited: no stale records.
            time.sleep(3.5)
            live["after_end"] = run.counters()
    finally:
        w.kill()
    return run_dir, live


def test_live_counters_show_the_learner_and_the_actor(trained):
    _, live = trained
    recs = live["records"]
    roles = {c["role"] for c in recs}
    assert {"learner", "actor"} <= roles, recs
    actor = next(c for c in recs if c["role"] == "actor")
    assert actor["env_steps"] > 0 and actor["pid"] > 0 and actor["heartbeat"] >= 1
    for k in ("transitions", "drops", "weight_version", "updates", "unix_s"):
        assert k in actor


def test_a_reader_attached_during_the_run_sees_nothing_after_it(trained):
    _, live = trained
    assert live["after_end"] == []


def test_a_fork_child_is_refused_and_the_parent_keeps_reading(trained):
    _, live = trained
    assert live["child_status"] == 0
    assert live["after_fork"], "no new learner record reached the parent after the fork"


def test_a_run_reader_works_from_another_thread(trained):
    run_dir, _ = trained
    run = navfleet.Run(run_dir)
    out = {}

    def other():
        try:
            out["recs"] = run.counters(wait=0.2)
        except BaseException as e:  # a PanicException would be a BaseException
            out["err"] = e

    t = threading.Thread(target=other)
    t.start()
    t.join(30)
    assert "err" not in out, out.get("err")
    run.close()  # from the main thread


def test_logs_and_summary_of_the_finished_run(trained):
    run_dir, _ = trained
    run = navfleet.Run(run_dir)
    assert run.info["prefix"]
    assert run.config["run"]["max_seconds"] == 12
    m = run.metrics(frame=False)
    assert m and isinstance(m, list) and isinstance(m[0], dict)
    eps = run.episodes(frame=False)
    assert eps and all({"episode", "return_mean", "len_mean"} <= e.keys() for e in eps)
    s = run.summary
    assert s is not None and not s["failed"]
    assert run.counters(wait=0.3) == []  # nobody publishes any more


def test_metrics_as_a_data_frame_when_pandas_is_there(trained):
    run_dir, _ = trained
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            navfleet.Run(run_dir).metrics(frame=True)
        assert isinstance(navfleet.Run(run_dir).metrics(), list)
    else:
        df = navfleet.Run(run_dir).metrics(frame=True)
        assert len(df) == len(navfleet.Run(run_dir).metrics(frame=False))


def test_checkpoint_weights_and_forward(trained):
    run_dir, _ = trained
    run = navfleet.Run(run_dir)
    assert run.checkpoints()
    pol = run.policy()
    w = run.checkpoint_weights()
    assert w["trunk.0.weight"].shape == (32, pol.obs_dim)
    assert all(v.dtype == np.float32 and np.isfinite(v).all() for v in w.values())
    obs = np.random.default_rng(0).normal(size=(16, pol.obs_dim)).astype(np.float32)
    q = pol.forward(obs)["q_values"]
    assert q.shape == (16, pol.num_actions)
    # The forward pass by hand from the weights (ReLU MLP) agrees.
    x = obs
    layers = sorted({k.rsplit(".", 1)[0] for k in w if k.startswith("trunk")},
                    key=lambda n: int(n.split(".")[1]))
    for n in layers:
        x = np.maximum(x @ w[n + ".weight"].T + w[n + ".bias"], 0)
    head = sorted({k.rsplit(".", 1)[0] for k in w if k.startswith("q.")},
                  key=lambda n: int(n.split(".")[1]))
    for i, n in enumerate(head):
        x = x @ w[n + ".weight"].T + w[n + ".bias"]
        if i < len(head) - 1:
            x = np.maximum(x, 0)
    np.testing.assert_allclose(q, x, rtol=1e-4, atol=1e-5)
    assert pol.act(obs[0]) == int(np.argmax(q[0]))


def test_evaluate_with_the_checkpoint_matches_launcher_eval(trained, launcher_cmd, tmp_path):
    run_dir, _ = trained
    assert_evaluate_matches_launcher_eval(run_dir, launcher_cmd, tmp_path, 4, 30)


def test_run_on_a_directory_that_is_not_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="no run.json"):
        navfleet.Run(tmp_path)
    with pytest.raises(ValueError):
        navfleet.Policy.load(str(tmp_path))


def test_onnx_export_matches_the_rust_forward_pass(trained, launcher_cmd, tmp_path):
    # Installed by scripts/bootstrap-pyenv.sh; a missing module fails the test (no skip).
    import onnxruntime as ort

    run_dir, _ = trained
    out = tmp_path / "policy.onnx"
    code, _, err = Watchdog(launcher_cmd("export", "--checkpoint", run_dir, "--format", "onnx",
                                         "--out", out), timeout=120).wait()
    assert code == 0, err
    pol = navfleet.Policy.load(str(run_dir))
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["obs"]
    assert [o.name for o in sess.get_outputs()] == ["q_values"]
    meta = sess.get_modelmeta().custom_metadata_map
    assert any(k.startswith("navfleet.") for k in meta)
    lo, hi = pol.spec().bounds()
    obs = np.random.default_rng(3).uniform(lo, hi, size=(1000, pol.obs_dim)).astype(np.float32)
    (onnx_q,) = sess.run(["q_values"], {"obs": obs})
    rust_q = pol.forward(obs)["q_values"]
    # Within 1e-5, relative to the value where |q| > 1: a trained Q-network's values reach ~100
    # here, where one f32 ulp is 7.6e-6 and two summation orders differ by a few ulps (measured
    # 2.3e-5 absolute, 2.7e-7 relative). tests/tests/export.rs checks 1e-5 absolute on
    # initialisation-scale networks of every kind.
    np.testing.assert_allclose(onnx_q, rust_q, rtol=1e-5, atol=1e-5)
    assert np.abs(onnx_q - rust_q).max() / max(1.0, np.abs(rust_q).max()) < 1e-6
