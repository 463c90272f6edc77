"""navfleet for Python: the worlds of both papers as Gymnasium environments, trained policies
from checkpoints, the LiDAR-spec study's evaluation protocol, and live or finished runs.

    import navfleet
    env = navfleet.make(world="dynamic_room", lidar="A3")          # gymnasium.Env
    venv = navfleet.make_vec(world="train_room", num_envs=64)      # gymnasium VectorEnv
    report = navfleet.evaluate(lambda obs: 2, world="train_room")  # the 100-target protocol
    policy = navfleet.Policy.load("runs/default-...")              # pure-Rust forward pass
    with navfleet.Run("runs/default-...") as run: print(run.counters())

Everything runs in navfleet's Rust crates (the `_native` extension); no PyTorch needed.
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

from . import _native
from ._native import EnvSpec, Policy, derive_seed, lidar_presets, world_presets
from .envs import NavfleetEnv, NavfleetVecEnv
from .run import Run

__version__ = _native.__version__

PathLike = Union[str, os.PathLike]

__all__ = [
    "EnvSpec",
    "NavfleetEnv",
    "NavfleetVecEnv",
    "Policy",
    "Run",
    "derive_seed",
    "evaluate",
    "lidar_presets",
    "make",
    "make_vec",
    "spec",
    "world_presets",
]


def spec(
    config: Union[PathLike, EnvSpec, None] = None,
    world: Optional[str] = None,
    lidar: Optional[str] = None,
    set: Sequence[str] = (),
) -> EnvSpec:
    """Resolves a run config, world and LiDAR spec into an EnvSpec.

    config: a run config TOML file (default: the embedded default that `launcher train` uses),
        or an EnvSpec to start from (e.g. `Policy.spec()`, a checkpoint's own config).
    world: a preset (see `world_presets()`: train_room, dynamic_room, random_000, unseen_static,
        ...) or an env fragment file; it replaces the config's [env.world] table and layers its
        robot/reward/episode tables.
    lidar: a LiDAR-spec study label A1..C5 (see `lidar_presets()`) or a fragment file; it
        replaces [env.lidar].
    set: overrides in the launcher's `--set` syntax, e.g. ["env.episode.max_steps=300"].
    Raises ValueError naming the offending key, value or file.
    """
    if isinstance(set, str):
        set = [set]
    return _native.resolve(
        config if config is None or isinstance(config, EnvSpec) else str(config),
        world,
        lidar,
        [str(s) for s in set],
    )


def _spec_of(spec_: Optional[EnvSpec], **kw: Any) -> EnvSpec:
    if spec_ is not None:
        if any(v not in (None, ()) for v in kw.values()):
            raise ValueError("pass either spec= or config=/world=/lidar=/set=, not both")
        return spec_
    return spec(**kw)


def make(
    config: Optional[PathLike] = None,
    lidar: Optional[str] = None,
    world: Optional[str] = None,
    set: Sequence[str] = (),
    spec: Optional[EnvSpec] = None,
    render_mode: Optional[str] = None,
    continuous: bool = False,
) -> NavfleetEnv:
    """A gymnasium.Env for a navfleet world (see `navfleet.spec` for the arguments).

    render_mode: None or "rgb_array" (`render()` returns an (H, W, 3) uint8 frame).
    continuous: a Box action space of the differential-drive robot's (v m/s, w rad/s) commands
        instead of its Discrete command grid (other robots: ValueError).
    """
    return NavfleetEnv(
        _spec_of(spec, config=config, world=world, lidar=lidar, set=set), render_mode=render_mode,
        continuous=continuous,
    )


def make_vec(
    config: Optional[PathLike] = None,
    lidar: Optional[str] = None,
    world: Optional[str] = None,
    set: Sequence[str] = (),
    num_envs: int = 64,
    spec: Optional[EnvSpec] = None,
    render_mode: Optional[str] = None,
) -> NavfleetVecEnv:
    """A gymnasium VectorEnv of `num_envs` worlds stepped in Rust by one call (SAME_STEP
    autoreset: an ended env's `obs` is its next episode's first observation and its last one
    is in `info["final_obs"]`)."""
    return NavfleetVecEnv(
        _spec_of(spec, config=config, world=world, lidar=lidar, set=set),
        num_envs=num_envs,
        render_mode=render_mode,
    )


def evaluate(
    policy_fn: Callable[[np.ndarray], Union[int, Sequence[float]]],
    config: Optional[PathLike] = None,
    lidar: Optional[str] = None,
    world: Optional[str] = None,
    set: Sequence[str] = (),
    spec: Optional[EnvSpec] = None,
    targets: int = 100,
    max_steps_per_target: int = 600,
    max_attempts: int = 10_000,
    seed: Optional[int] = None,
    record_trajectory: bool = False,
) -> dict:
    """The LiDAR-spec study's evaluation protocol (§3.2) with any callable `policy_fn(obs) ->
    action`: new target on reach, restart from the origin after a collision or
    `max_steps_per_target` steps, until `targets` targets are reached. `policy_fn` returns a
    discrete action (an int), or for a differential-drive robot a command (v m/s, w rad/s)
    inside its box, as a continuous `Policy.act` does. Returns the report of
    `launcher eval` (success_rate, total_score, collisions, timeouts, steps_per_target,
    attempt_log, ...). `seed` defaults to the one `launcher eval` derives from the run seed."""
    s = _spec_of(spec, config=config, world=world, lidar=lidar, set=set)
    text = _native.evaluate(
        s,
        policy_fn,
        targets=targets,
        max_steps_per_target=max_steps_per_target,
        max_attempts=max_attempts,
        seed=seed,
        record_trajectory=record_trajectory,
    )
    return json.loads(text)


def _register() -> None:
    import gymnasium

    if "navfleet/Nav-v0" not in gymnasium.registry:
        gymnasium.register(
            id="navfleet/Nav-v0",
            entry_point="navfleet.envs:make_env",
            vector_entry_point="navfleet.envs:make_vector_env",
        )


_register()
