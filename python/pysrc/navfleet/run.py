"""`Run`: a live or finished navfleet run directory, seen from Python.

    with navfleet.Run("runs/default-20261217-101500") as run:
        print(run.info["prefix"], run.config["learner"]["algo"])
        for c in run.counters():            # live processes only, over iceoryx2
            print(c["role"], c["id"], c["env_steps"])
        df = run.metrics(frame=True)         # metrics.jsonl as a pandas DataFrame
        w = run.checkpoint_weights()         # the run's policy (kept, else newest), numpy arrays

Counters are read over iceoryx2 by navfleet's own protocol crate, unverified (Python holds no
run secret: display only, like `launcher stats`). A `Run` must not be used in a fork child:
open a new one there (pass the run directory, not the object).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any, Optional, Union

from . import _native

_LOGS = {
    "metrics": "metrics.jsonl",
    "episodes": "episodes.jsonl",
    "evals": "evals.jsonl",
    "throughput": "throughput.jsonl",
    "incarnations": "incarnations.jsonl",
}


def _read_jsonl(path: Path) -> list[dict]:
    """Complete lines of a JSON-lines file (a live run may be writing the last one)."""
    if not path.is_file():
        return []
    out = []
    with open(path, "rb") as f:
        data = f.read()
    for line in data.split(b"\n"):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except ValueError:  # JSONDecodeError, or UnicodeDecodeError mid-character
            # Only the unterminated last line of a file being written can be partial.
            if not data.endswith(line):
                raise
    return out


def _frame(rows: list[dict], frame: Optional[bool]):
    if frame is False:
        return rows
    try:
        import pandas as pd
    except ImportError:
        if frame:
            raise ImportError("frame=True needs pandas (pip install pandas)") from None
        return rows
    return pd.DataFrame(rows)


class Run:
    """A run directory (live or finished). See the module docs."""

    def __init__(self, run_dir: Union[str, "os.PathLike[str]"]):
        self.dir = Path(run_dir)
        if not (self.dir / "run.json").is_file():
            raise FileNotFoundError(f"{self.dir}: not a navfleet run directory (no run.json)")
        self._counters: Optional[_native.RunCounters] = None

    # -- records ---------------------------------------------------------------------------
    @property
    def info(self) -> dict:
        """run.json: name, prefix, seed, actors, config hash, git revision, command."""
        return json.loads((self.dir / "run.json").read_text())

    @property
    def config(self) -> dict:
        """The resolved config (config.toml) as nested dicts."""
        return json.loads(_native.toml_to_json((self.dir / "config.toml").read_text()))

    @property
    def summary(self) -> Optional[dict]:
        """summary.json of a finished run (None while it runs)."""
        p = self.dir / "summary.json"
        return json.loads(p.read_text()) if p.is_file() else None

    def _log(self, name: str, frame: Optional[bool]):
        return _frame(_read_jsonl(self.dir / _LOGS[name]), frame)

    def metrics(self, frame: Optional[bool] = None):
        """metrics.jsonl (the learner's periodic metrics): a list of dicts, or a pandas
        DataFrame when pandas is installed (frame=None), or always (frame=True) / never
        (frame=False)."""
        return self._log("metrics", frame)

    def episodes(self, frame: Optional[bool] = None):
        """episodes.jsonl: one record per finished training episode (see `metrics`)."""
        return self._log("episodes", frame)

    def evals(self, frame: Optional[bool] = None):
        """evals.jsonl: the periodic greedy evaluations (see `metrics`)."""
        return self._log("evals", frame)

    def throughput(self, frame: Optional[bool] = None):
        """throughput.jsonl: the launcher's per-second rates (see `metrics`)."""
        return self._log("throughput", frame)

    def incarnations(self, frame: Optional[bool] = None):
        """incarnations.jsonl: every process death the launcher saw (see `metrics`)."""
        return self._log("incarnations", frame)

    # -- checkpoints -----------------------------------------------------------------------
    def checkpoints(self) -> list[Path]:
        """Checkpoint directories, oldest first."""
        d = self.dir / "checkpoints"
        if not d.is_dir():
            return []
        return sorted(p for p in d.iterdir()
                      if p.name.startswith("ckpt-") and (p / "model.safetensors").is_file())

    def policy(self) -> "_native.Policy":
        """The run's policy (pure-Rust forward pass): the kept checkpoint that met the run's
        target when `summary.json` names one, else the newest checkpoint."""
        return _native.Policy.load(str(self.dir))

    def checkpoint_weights(self) -> dict:
        """The network weights of `policy()`, name -> float32 numpy array."""
        return self.policy().weights()

    # -- live counters ---------------------------------------------------------------------
    def counters(self, wait: float = 1.5, max_age: float = 3.0) -> list[dict]:
        """The latest counters record of every live process of the run (role, id, pid,
        env_steps, transitions, updates, weight_version, ...). Processes publish about once a
        second; records older than `max_age` seconds are left out (their process has stopped
        publishing: exited or hung). A reader that just attached waits up to `wait` seconds
        for the first records. Empty for a finished run."""

        def fresh(recs: list[dict]) -> list[dict]:
            now = time.time()
            return [c for c in recs if now - c["unix_s"] <= max_age]

        if self._counters is None:
            self._counters = _native.RunCounters(str(self.dir))
            deadline = time.monotonic() + wait
            recs = fresh(self._counters.poll())
            while not recs and time.monotonic() < deadline:
                time.sleep(0.05)
                recs = fresh(self._counters.poll())
            return recs
        return fresh(self._counters.poll())

    def close(self) -> None:
        """Releases the iceoryx2 reader (also done on garbage collection)."""
        if self._counters is not None:
            self._counters.close()
            self._counters = None

    def __enter__(self) -> "Run":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Run({str(self.dir)!r})"
