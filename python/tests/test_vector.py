"""navfleet.make_vec: shapes, SAME_STEP autoreset (final observations, the next episode's first
observation), agreement of every env with a single Env of the derived seed, and registration."""

import gymnasium
import numpy as np
import pytest

import navfleet
from navfleet import _native


def test_shapes_and_dtypes():
    v = navfleet.make_vec(world="train_room", num_envs=8)
    obs, info = v.reset(seed=1)
    assert obs.shape == (8, 4) and obs.dtype == np.float32  # A1: nearest (d, phi) + goal
    obs, rew, term, trunc, info = v.step(v.action_space.sample())
    assert rew.shape == (8,) and rew.dtype == np.float32
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_
    assert v.single_observation_space.shape == (4,)
    assert v.action_space.shape == (8,)


def test_autoreset_matches_single_envs_of_the_derived_seeds():
    k, seed = 6, 11
    spec = navfleet.spec(world="dynamic_room", lidar="A3", set=["env.episode.max_steps=30"])
    v = navfleet.make_vec(spec=spec, num_envs=k)
    singles = [_native.Env(spec, navfleet.derive_seed(seed, i)) for i in range(k)]
    obs, _ = v.reset(seed=seed)
    for i, e in enumerate(singles):
        np.testing.assert_array_equal(obs[i], e.observation())
    rng = np.random.default_rng(4)
    ended = 0
    ret = [0.0] * k
    for _ in range(200):
        a = rng.integers(0, 5, size=k)
        obs, rew, term, trunc, info = v.step(a)
        done = term | trunc
        for i, e in enumerate(singles):
            o, r, t, tr, inf = e.step(int(a[i]))
            ret[i] = inf["episode_return"]
            assert (r, t, tr) == (rew[i], term[i], trunc[i])
            if t or tr:
                # SAME_STEP: the last observation is in info, obs is the next episode's first.
                assert info["_final_obs"][i]
                np.testing.assert_array_equal(info["final_obs"][i], o)
                np.testing.assert_array_equal(obs[i], e.reset())
                assert info["_final_length"][i] and info["final_length"][i] == inf["episode_steps"]
                assert info["final_return"][i] == pytest.approx(ret[i], rel=1e-5, abs=1e-4)
                ended += 1
            else:
                np.testing.assert_array_equal(obs[i], o)
                if "final_obs" in info:
                    assert info["final_obs"][i] is None and not info["_final_obs"][i]
        assert done.sum() == (info["_final_obs"].sum() if "_final_obs" in info else 0)
    assert ended >= k  # every env ended at least one episode at 30 steps


def test_reset_with_the_same_seed_repeats_and_without_continues():
    v = navfleet.make_vec(num_envs=4)
    a, _ = v.reset(seed=7)
    b, _ = v.reset(seed=7)
    np.testing.assert_array_equal(a, b)
    c, _ = v.reset()
    assert not np.array_equal(a, c)


def test_arrays_are_fresh_every_step():
    v = navfleet.make_vec(num_envs=2)
    o1, _ = v.reset(seed=1)
    o2, *_ = v.step(np.array([0, 1]))
    o3, *_ = v.step(np.array([0, 1]))
    assert not np.shares_memory(o2, o3) and not np.shares_memory(o1, o2)


def test_bad_actions_are_errors():
    v = navfleet.make_vec(num_envs=3)
    v.reset(seed=0)
    with pytest.raises(ValueError, match="3 envs"):
        v.step(np.array([0, 1]))
    with pytest.raises(ValueError, match="action 9"):
        v.step(np.array([0, 9, 1]))
    with pytest.raises(ValueError, match="num_envs=0: must be"):
        navfleet.make_vec(num_envs=0)


def test_gymnasium_make_vec_uses_the_rust_vector_env():
    v = gymnasium.make_vec("navfleet/Nav-v0", num_envs=5, vectorization_mode="vector_entry_point",
                           world="random_000")
    assert isinstance(v, navfleet.NavfleetVecEnv)
    obs, _ = v.reset(seed=1)
    assert obs.shape == (5, v.single_observation_space.shape[0])
    obs2, _ = gymnasium.make_vec("navfleet/Nav-v0", num_envs=5,
                                 vectorization_mode="vector_entry_point",
                                 world="random_000").reset(seed=1)
    np.testing.assert_array_equal(obs, obs2)


def test_record_episode_statistics_accepts_same_step_autoreset():
    v = gymnasium.wrappers.vector.RecordEpisodeStatistics(
        navfleet.make_vec(num_envs=4, set=["env.episode.max_steps=10"]))
    v.reset(seed=0)
    seen = []
    for _ in range(12):
        _, _, _, _, info = v.step(v.action_space.sample())
        if "episode" in info:
            seen.append(info["episode"]["l"][info["_episode"]])
    # Every env ends its first episode by step 10 (collision or the limit).
    assert seen and all(1 <= n <= 10 for l in seen for n in l)


def test_partial_reset_and_float_actions_are_refused():
    v = navfleet.make_vec(num_envs=3)
    v.reset(seed=0)
    with pytest.raises(ValueError, match="reset_mask"):
        v.reset(options={"reset_mask": np.array([True, False, True])})
    with pytest.raises(TypeError, match="integers"):
        v.step(np.array([0.9, 1.0, 2.0]))
    with pytest.raises(ValueError, match="at most 65536"):
        navfleet.make_vec(num_envs=10**6)


def test_final_info_follows_sync_vector_env():
    v = navfleet.make_vec(num_envs=4, set=["env.episode.max_steps=5"])
    v.reset(seed=2)
    for _ in range(5):
        _, _, term, trunc, info = v.step(np.zeros(4, dtype=np.int64))
    done = term | trunc
    assert done.any()
    np.testing.assert_array_equal(info["_final_info"], done)
    fi = info["final_info"]
    np.testing.assert_array_equal(fi["_episode_length"], done)
    assert all(fi["episode_length"][done] >= 1)
