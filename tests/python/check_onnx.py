#!/usr/bin/env python3
"""Runs a model written by `launcher export --format onnx` in onnxruntime, as tests/tests/export.rs
runs it, after checking it with the `onnx` package's checker (full_check, shape inference).

Usage: check_onnx.py MODEL IN_DIR OUT_DIR

- IN_DIR/obs.f32: the observations, float32 little-endian, row-major [batch, obs_dim]; when
  the model has a `pair_order` input also IN_DIR/pair_order.i64 (int64 LE [batch, pairs]) and
  IN_DIR/shuffle_keys.json (each row's shuffle key, a JSON list of integers).
- Checks: onnx.checker.check_model(full_check=True); IR 8, opset 17; input `obs` (and
  `pair_order`) and outputs `q_values`, or `logits` + `value`, or for a Gaussian policy
  (metadata `navfleet.log_std`) `action` + `mean` + `value`, with the symbolic dim `batch`;
  the navfleet.* metadata (observation layout of obs_dim elements, one action meaning per action,
  the pair_order doc for per-sample shuffles); every row of the given pair_order equals the
  permutation computed here from the metadata's description and that row's key; a batch of one
  observation gives row 0's outputs.
- Writes OUT_DIR/<output>.f32 (float32 LE) for every output; for a `pair_order` model also
  OUT_DIR/identity.<output>.f32, the outputs with the identity order in every row.

Prints `check_onnx: OK ...` and exits 0, or prints the failure and exits 1.
"""

import json
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort

M64 = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15


def mix64(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def permutation(seed: int, key: int, n: int) -> list:
    """navfleet's permutation(seed, key), written from the model's navfleet.pair_order text."""
    state = mix64(seed ^ mix64((key + GAMMA) & M64))
    p = list(range(n))
    for i in range(n - 1, 0, -1):
        state = (state + GAMMA) & M64
        j = (mix64(state) * (i + 1)) >> 64
        p[i], p[j] = p[j], p[i]
    return p


def dims(vi) -> list:
    return [d.dim_param if d.HasField("dim_param") else d.dim_value
            for d in vi.type.tensor_type.shape.dim]


def fail(msg: str):
    print(f"check_onnx: FAIL {msg}")
    sys.exit(1)


def main():
    model_path, in_dir, out_dir = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    model = onnx.load(str(model_path))
    onnx.checker.check_model(model, full_check=True)
    if model.ir_version != 8 or [(o.domain, o.version) for o in model.opset_import] != [("", 17)]:
        fail(f"ir_version {model.ir_version}, opsets {model.opset_import}")
    meta = {p.key: p.value for p in model.metadata_props}
    obs_dim, n_actions = int(meta["navfleet.obs_dim"]), int(meta["navfleet.n_actions"])
    kind = meta["navfleet.network_kind"]
    layout = json.loads(meta["navfleet.observation_layout"])
    if len(layout) != obs_dim or [e["index"] for e in layout] != list(range(obs_dim)):
        fail(f"observation layout has {len(layout)} elements for obs_dim {obs_dim}")
    if len(json.loads(meta["navfleet.actions"])) != n_actions:
        fail("navfleet.actions does not have one entry per action")
    json.loads(meta["navfleet.lidar"])
    for k in ["navfleet.version", "navfleet.layout_hash", "navfleet.checkpoint.version",
              "navfleet.checkpoint.env_steps", "navfleet.observation", "navfleet.outputs",
              "navfleet.goal_encoding"]:
        if not meta.get(k):
            fail(f"metadata {k} missing")

    g = model.graph
    inputs = {i.name: dims(i) for i in g.input}
    outputs = {o.name: dims(o) for o in g.output}
    per_sample = "pair_order" in inputs
    want_in = {"obs": ["batch", obs_dim]}
    if kind == "local_notion_actor_critic":
        ln = json.loads(meta["navfleet.local_notion"])
        if ln["shuffle"] == "per_sample":
            want_in["pair_order"] = ["batch", ln["n_pairs"]]
            if "navfleet.pair_order" not in meta:
                fail("per-sample model without the navfleet.pair_order doc")
    if inputs != want_in:
        fail(f"inputs {inputs}, expected {want_in}")
    gaussian = "navfleet.log_std" in meta
    if kind in ("mlp_q", "dueling_q"):
        want_out = {"q_values": ["batch", n_actions]}
    elif gaussian:
        if len(json.loads(meta["navfleet.log_std"])) != n_actions:
            fail("navfleet.log_std does not have one entry per command axis")
        want_out = {"action": ["batch", n_actions], "mean": ["batch", n_actions],
                    "value": ["batch", 1]}
    else:
        want_out = {"logits": ["batch", n_actions], "value": ["batch", 1]}
    if outputs != want_out:
        fail(f"outputs {outputs}, expected {want_out}")

    obs = np.fromfile(in_dir / "obs.f32", dtype="<f4").reshape(-1, obs_dim)
    feeds = {"obs": obs}
    if per_sample:
        n_pairs = want_in["pair_order"][1]
        order = np.fromfile(in_dir / "pair_order.i64", dtype="<i8").reshape(-1, n_pairs)
        keys = json.loads((in_dir / "shuffle_keys.json").read_text())
        for b, key in enumerate(keys):
            if order[b].tolist() != permutation(ln["shuffle_seed"], key, n_pairs):
                fail(f"row {b}: the Rust permutation differs from the documented one")
        feeds["pair_order"] = order
    sess = ort.InferenceSession(str(model_path), providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    outs = sess.run(names, feeds)
    for n, v in zip(names, outs):
        if v.shape[0] != obs.shape[0] or v.dtype != np.float32:
            fail(f"output {n}: shape {v.shape}, dtype {v.dtype}")
        v.astype("<f4").tofile(out_dir / f"{n}.f32")
    # One observation alone gives the same row (the batch dimension is symbolic).
    one = sess.run(names, {k: v[:1] for k, v in feeds.items()})
    for n, a, b in zip(names, outs, one):
        if not np.allclose(a[:1], b, atol=1e-6):
            fail(f"output {n}: batch of 1 differs from row 0 of the batch")
    if per_sample:
        ident = np.tile(np.arange(n_pairs, dtype=np.int64), (obs.shape[0], 1))
        for n, v in zip(names, sess.run(names, {"obs": obs, "pair_order": ident})):
            v.astype("<f4").tofile(out_dir / f"identity.{n}.f32")
    print(f"check_onnx: OK kind={kind} batch={obs.shape[0]} inputs={','.join(inputs)} "
          f"outputs={','.join(names)} onnx={onnx.__version__} onnxruntime={ort.__version__}")


if __name__ == "__main__":
    main()
