"""Gymnasium classes over navfleet's Rust envs: `NavfleetEnv` (one world) and `NavfleetVecEnv`
(K worlds stepped by one Rust call, SAME_STEP autoreset).

Seeding follows the Rust `Env` exactly: `reset(seed=s)` builds `Env(spec, s)`, so a seed and an
action sequence give the trajectory `navfleet_core::sim::Env::new(cfg, s)` gives; `reset()`
without a seed starts the next episode of the same stream. Before any seed, the env is seeded
from gymnasium's `np_random`. A vector env reset with seed s builds env i with
`derive_seed(s, i)`, as the Rust `VecEnv` and the actors do.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native


def _spaces(spec: "_native.EnvSpec") -> tuple[spaces.Box, spaces.Discrete]:
    lo, hi = spec.bounds()
    return spaces.Box(lo, hi, dtype=np.float32), spaces.Discrete(spec.num_actions)


class NavfleetEnv(gymnasium.Env):
    """One navfleet world as a gymnasium.Env (see the module docs for seeding).

    Observation: raw SI units, layout in `observation_names`. Actions: Discrete(n) (the robot's
    angular speeds, the holonomic robot's directions, or the differential drive's command grid),
    or with `continuous=True` the differential drive's (v, w) box. terminated = collision (or a reach with
    `on_reach = "end"`); truncated = `episode.max_steps`. info: `reached`, `collided`,
    `nan_reset` of the step, `episode_steps`, `episode_return`, and the counters
    `targets_reached` and `collisions` since the env was last built (`reset(seed=...)` builds a
    new one).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, spec: "_native.EnvSpec", render_mode: Optional[str] = None,
                 render_size: tuple[int, int] = (400, 400), continuous: bool = False):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r}: navfleet renders only 'rgb_array'")
        self.spec_ = spec
        self.render_mode = render_mode
        self.render_size = render_size
        self.observation_space, self.action_space = _spaces(spec)
        # continuous=True: the differential-drive robot's (v m/s, w rad/s) command box.
        self.continuous = bool(continuous)
        if self.continuous:
            box = spec.command_box
            if box is None:
                raise ValueError("continuous=True: only a diff_drive robot (robot.model.kind = "
                                 "\"diff_drive\") takes continuous commands")
            hi = np.array(box, dtype=np.float32)
            self.action_space = spaces.Box(-hi, hi, dtype=np.float32)
        self.observation_names = spec.observation_names()
        self._env: Optional[_native.Env] = None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env = _native.Env(self.spec_, int(seed))
            obs = self._env.observation()
        elif self._env is None:
            s = int(self.np_random.integers(0, 2**63 - 1))
            self._env = _native.Env(self.spec_, s)
            obs = self._env.observation()
        else:
            obs = self._env.reset()
        return obs, self._info({})

    def _info(self, step_info: dict) -> dict:
        st = self._env.stats()
        step_info["targets_reached"] = st["targets_reached"]
        step_info["collisions"] = st["collisions"]
        return step_info

    def step(self, action):
        if self._env is None:
            raise RuntimeError("call reset() before step()")
        if self.continuous:
            v, w = np.asarray(action, dtype=np.float64).reshape(2)
            obs, reward, terminated, truncated, info = self._env.step_command(float(v), float(w))
        else:
            obs, reward, terminated, truncated, info = self._env.step(int(action))
        return obs, float(reward), bool(terminated), bool(truncated), self._info(info)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._env is None:
            raise RuntimeError("call reset() before render()")
        w, h = self.render_size
        return self._env.render(w, h)

    @property
    def native(self) -> "_native.Env":
        """The Rust env (robot_pose, target, ranges, stats)."""
        if self._env is None:
            raise RuntimeError("call reset() first")
        return self._env


class NavfleetVecEnv(VectorEnv):
    """K navfleet worlds stepped by one Rust call, gymnasium SAME_STEP autoreset.

    `step` returns obs (K, d) float32, rewards (K,) float32, terminated/truncated (K,) bool and
    info with `final_obs` (object array, the last observation where an episode ended, else None)
    and its mask `_final_obs`, `reached` (K,), `final_return` / `final_length` (K,: return and
    length of the episodes that ended; NaN / 0 elsewhere) with masks `_final_return` /
    `_final_length`, and, as SyncVectorEnv gives them, `final_info` / `_final_info` (the ended
    episodes' last-step `reached`, `episode_return`, `episode_length`). gymnasium's
    RecordEpisodeStatistics works on top (it adds "episode"). `reset(options={"reset_mask": ...})`
    is refused: ended envs reset themselves.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, spec: "_native.EnvSpec", num_envs: int = 64,
                 render_mode: Optional[str] = None, render_size: tuple[int, int] = (400, 400)):
        if not 1 <= int(num_envs) <= 65_536:  # the Rust VecEnv's bound (python/src/env.rs)
            raise ValueError(f"num_envs={num_envs}: must be in 1..=65536 (at most 65536)")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r}: navfleet renders only 'rgb_array'")
        self.spec_ = spec
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.render_size = render_size
        self.single_observation_space, self.single_action_space = _spaces(spec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_names = spec.observation_names()
        self._env: Optional[_native.VecEnv] = None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        if options and "reset_mask" in options:
            raise ValueError("options['reset_mask']: navfleet's VecEnv resets all envs or none; "
                             "ended envs are reset automatically (SAME_STEP)")
        super().reset(seed=seed)
        if seed is not None or self._env is None:
            s = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
            # A new VecEnv has already reset every env: its current observations are the first.
            self._env = _native.VecEnv(self.spec_, self.num_envs, s)
            obs = self._env.observation()
        else:
            obs = self._env.reset()
        return obs, {}

    def step(self, actions):
        if self._env is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"actions must be integers, got an array of {a.dtype}")
        a = np.ascontiguousarray(a, dtype=np.int64).reshape(-1)
        obs, rew, term, trunc, final_obs, reached, fret, flen = self._env.step(a)
        done = term | trunc
        info: dict[str, Any] = {"reached": reached, "_reached": np.ones(self.num_envs, bool)}
        if done.any():
            fo = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                fo[i] = final_obs[i]
            info["final_obs"] = fo
            info["_final_obs"] = done
            # Not "episode": that key belongs to gymnasium's RecordEpisodeStatistics.
            info["final_return"] = fret
            info["_final_return"] = done
            info["final_length"] = flen
            info["_final_length"] = done
            # As SyncVectorEnv (SAME_STEP): the ended episodes' last-step info.
            info["final_info"] = {"reached": reached, "_reached": done,
                                  "episode_return": fret, "_episode_return": done,
                                  "episode_length": flen, "_episode_length": done}
            info["_final_info"] = done
        return obs, rew, term, trunc, info

    def render(self):
        if self.render_mode != "rgb_array" or self._env is None:
            return None
        w, h = self.render_size
        return tuple(self._env.render(i, w, h) for i in range(self.num_envs))

    @property
    def native(self) -> "_native.VecEnv":
        """The Rust VecEnv (stats, render of one env)."""
        if self._env is None:
            raise RuntimeError("call reset() first")
        return self._env


def make_env(render_mode: Optional[str] = None, **kw: Any) -> NavfleetEnv:
    """gymnasium.make("navfleet/Nav-v0", world=..., lidar=..., config=..., set=[...])."""
    from . import spec

    return NavfleetEnv(spec(**kw), render_mode=render_mode)


def make_vector_env(num_envs: int = 64, render_mode: Optional[str] = None,
                    **kw: Any) -> NavfleetVecEnv:
    """gymnasium.make_vec("navfleet/Nav-v0", num_envs=K, vectorization_mode="vector_entry_point")."""
    from . import spec

    return NavfleetVecEnv(spec(**kw), num_envs=num_envs, render_mode=render_mode)
