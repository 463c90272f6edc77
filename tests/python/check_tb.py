#!/usr/bin/env python3
"""Checks a run's TensorBoard event files (<run>/tb/) against its JSON lines, with the reader of
the real `tensorboard` package (EventAccumulator), as launcher/tests/tensorboard.rs runs it.

Usage: check_tb.py RUN_DIR DOCS_METRICS_MD

- Scalars: every numeric field of every complete line of metrics.jsonl, evals.jsonl,
  throughput.jsonl and episodes.jsonl appears under the tag docs/metrics.md's "TensorBoard tags"
  table gives it, at the documented step, with the same value in float32, the same number of
  points in the same order, and no tag is there that the logs do not explain.
- Text: `config` is config.toml and `run` is run.json, as markdown code blocks.
- HParams: experiment, session start with algo, lr, gamma, seed and every `--set` key of the
  command line (with the resolved config's value), and a session end matching summary.json.

Prints `check_tb: OK ...` and exits 0, or lists every mismatch and exits 1.
"""

import json
import re
import sys
import tomllib
from collections import defaultdict
from pathlib import Path

import numpy as np
from tensorboard.backend.event_processing import event_accumulator as ea
from tensorboard.plugins.hparams import plugin_data_pb2

STEP = {
    "metrics.jsonl": "env_steps",
    "evals.jsonl": "env_steps",
    "throughput.jsonl": "received",
    "episodes.jsonl": "received",
}


def documented(docs: Path) -> dict:
    """(file, field) -> tag, from the docs table."""
    text = docs.read_text()
    section = text[text.index("# TensorBoard tags"):]
    table = {}
    for line in section.splitlines():
        if line.startswith("| `"):
            cells = [re.search(r"`([^`]*)`", c) for c in line.split("|")[1:4]]
            f, k, t = (m.group(1) for m in cells)
            table[(f, k)] = t
    return table


def complete_lines(path: Path):
    text = path.read_text() if path.exists() else ""
    return [l for l in text[: text.rfind("\n") + 1].split("\n") if l.strip()]


def expected_scalars(run: Path, table: dict, errors: list) -> dict:
    exp = defaultdict(list)
    for file, step_field in STEP.items():
        for no, line in enumerate(complete_lines(run / file), 1):
            obj = json.loads(line)
            step = int(obj[step_field])
            for key, v in obj.items():
                if key == step_field or v is None or isinstance(v, (str, bool)):
                    continue
                tag = table.get((file, key))
                if tag is None:
                    errors.append(f"{file}:{no}: field {key} is not in the docs table")
                    continue
                if isinstance(v, list):
                    if not tag.endswith("/<id>"):
                        errors.append(f"{file}: {key} is a list but its tag {tag} has no /<id>")
                        continue
                    for ident, x in v:
                        exp[tag.replace("<id>", str(ident))].append((step, np.float32(x)))
                else:
                    exp[tag].append((step, np.float32(v)))
    return exp


def text_of(acc, tag: str) -> str:
    # The latest step: the "run" text is written again whenever run.json changes.
    return acc.Tensors(tag)[-1].tensor_proto.string_val[0].decode()


def set_keys(command: list) -> dict:
    out = {}
    for i, a in enumerate(command):
        kv = command[i + 1] if a == "--set" and i + 1 < len(command) else (
            a[len("--set="):] if a.startswith("--set=") else None)
        if kv and "=" in kv:
            k, v = kv.split("=", 1)
            out[k.strip()] = v
    return out


def lookup(cfg: dict, key: str):
    node = cfg
    for part in key.split("."):
        node = node[part]
    return node


def main() -> int:
    run, docs = Path(sys.argv[1]), Path(sys.argv[2])
    errors = []
    table = documented(docs)
    files = [p for p in (run / "tb").iterdir() if "tfevents" in p.name]
    if len(files) != 1:
        errors.append(f"expected one event file in {run / 'tb'}, found {[p.name for p in files]}")
    acc = ea.EventAccumulator(str(run / "tb"), size_guidance={ea.SCALARS: 0, ea.TENSORS: 0})
    acc.Reload()
    tags = acc.Tags()

    exp = expected_scalars(run, table, errors)
    got_tags = set(tags["scalars"])
    for t in sorted(set(exp) - got_tags):
        errors.append(f"scalar tag {t} missing ({len(exp[t])} points expected)")
    for t in sorted(got_tags - set(exp)):
        errors.append(f"scalar tag {t} in the event file but in no log line")
    points = 0
    for t in sorted(set(exp) & got_tags):
        got = [(e.step, np.float32(e.value)) for e in acc.Scalars(t)]
        points += len(got)
        if got != exp[t]:
            at = next((i for i, (g, e) in enumerate(zip(got, exp[t])) if g != e), min(len(got), len(exp[t])))
            errors.append(
                f"{t}: {len(got)} points != {len(exp[t])} expected; first difference at point {at}: "
                f"got {got[at:at + 3]}, expected {exp[t][at:at + 3]}"
            )

    cfg_text = (run / "config.toml").read_text()
    cfg = tomllib.loads(cfg_text)
    rec = json.loads((run / "run.json").read_text())
    for tag, want in [("config", f"```toml\n{cfg_text.rstrip()}\n```"),
                      ("run", f"```json\n{(run / 'run.json').read_text().rstrip()}\n```")]:
        if tag not in tags["tensors"]:
            errors.append(f"text {tag} missing")
        elif text_of(acc, tag) != want:
            errors.append(f"text {tag} differs from the file")

    content = acc.PluginTagToContent("hparams")
    hp = {t: plugin_data_pb2.HParamsPluginData.FromString(c) for t, c in content.items()}
    start = hp.get("_hparams_/session_start_info")
    exp_info = hp.get("_hparams_/experiment")
    if start is None or exp_info is None:
        errors.append(f"hparams experiment/session start missing: {sorted(hp)}")
    else:
        h = start.session_start_info.hparams
        algo = cfg["learner"]["algo"]
        want = {"algo": algo, "lr": cfg["learner"][algo]["lr"],
                "gamma": cfg["learner"][algo]["gamma"], "seed": cfg["run"]["seed"],
                "actors": rec["actors"]}
        for k, raw in set_keys(rec["command"]).items():
            want[k] = lookup(cfg, k)
        for k, w in want.items():
            if k not in h:
                errors.append(f"hparam {k} missing (have {sorted(h)})")
                continue
            v = h[k]
            kind = v.WhichOneof("kind")
            got = {"number_value": v.number_value, "string_value": v.string_value,
                   "bool_value": v.bool_value}[kind]
            if isinstance(w, (list, dict)):
                ok = kind == "string_value"
            elif isinstance(w, bool):
                ok = kind == "bool_value" and got == w
            elif isinstance(w, (int, float)):
                ok = kind == "number_value" and got == float(w)
            else:
                ok = kind == "string_value" and got == w
            if not ok:
                errors.append(f"hparam {k} = {got!r}, want {w!r}")
        infos = {i.name for i in exp_info.experiment.hparam_infos}
        if infos != set(h):
            errors.append(f"experiment hparam_infos {sorted(infos)} != session hparams {sorted(h)}")
        metrics = {m.name.tag for m in exp_info.experiment.metric_infos}
        if "eval/success_rate" not in metrics:
            errors.append(f"eval/success_rate not among the hparams metrics {sorted(metrics)}")
    summary = run / "summary.json"
    if summary.exists():
        end = hp.get("_hparams_/session_end_info")
        want_status = 2 if json.loads(summary.read_text())["failed"] else 1
        if end is None or end.session_end_info.status != want_status:
            errors.append(f"session end {end} != status {want_status}")

    if errors:
        for e in errors:
            print(f"check_tb: {e}", file=sys.stderr)
        return 1
    per_file = {f: len(complete_lines(run / f)) for f in STEP}
    print(f"check_tb: OK tags={len(got_tags)} points={points} lines={per_file} "
          f"hparams={len(start.session_start_info.hparams)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
