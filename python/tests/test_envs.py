"""navfleet.make: gymnasium's env checker on the three kinds of world, spaces, info, render,
and clear errors for bad input."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import navfleet

# The LiDAR-spec study's training room (001), its dynamic variant, and the point-pairs paper's
# random world (000).
WORLDS = [("train_room", "A1"), ("dynamic_room", "A3"), ("random_000", None)]


@pytest.mark.parametrize("world,lidar", WORLDS)
def test_check_env_passes(world, lidar):
    env = navfleet.make(world=world, lidar=lidar, render_mode="rgb_array")
    check_env(env, skip_render_check=False)


@pytest.mark.parametrize("world,lidar", WORLDS)
def test_observations_stay_inside_the_declared_space(world, lidar):
    env = navfleet.make(world=world, lidar=lidar)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    for _ in range(2000):
        obs, r, term, trunc, info = env.step(int(rng.integers(env.action_space.n)))
        assert env.observation_space.contains(obs), (obs, env.observation_names)
        assert np.isfinite(r)
        if term or trunc:
            obs, _ = env.reset()


def test_spaces_match_the_config():
    env = navfleet.make(world="train_room", lidar="B4")
    # B4: 7 distances + (goal distance, bearing); 5 angular speeds.
    assert env.observation_space.shape == (9,)
    assert env.action_space.n == 5
    assert env.observation_names[0] == "lidar_ray_1_distance_m"
    assert env.observation_names[-2:] == ["goal_distance_m", "goal_bearing_rad"]
    pp = navfleet.make(world="random_000")
    assert pp.observation_names[-2:] == ["robot_minus_goal_x_m", "robot_minus_goal_y_m"]


def test_observation_history_and_motion_are_named_and_bounded():
    env = navfleet.make(
        world="dynamic_room",
        lidar="B4",
        set=[
            "env.observation.history=2",
            "env.observation.history_stride=2",
            "env.observation.last_command=true",
            "env.observation.velocity=true",
        ],
    )
    # 7 distances + 2 goal values + 2 blocks of 7 differences + command + velocity.
    assert env.observation_space.shape == (7 + 2 + 14 + 4,)
    names = env.observation_names
    assert names[9] == "lidar_ray_1_distance_m_diff_2"
    assert names[16] == "lidar_ray_1_distance_m_diff_4"
    assert names[-4:] == [
        "last_command_v_mps",
        "last_command_omega_radps",
        "velocity_v_mps",
        "velocity_omega_radps",
    ]
    obs, _ = env.reset(seed=2)
    assert np.all(obs[9:23] == 0.0)
    obs2, *_ = env.step(4)
    assert np.allclose(obs2[9:16], obs2[:7] - obs[:7])
    assert obs2[-4:].tolist() == [0.5, 4.0, 0.5, 4.0]
    assert env.observation_space.contains(obs2)


def test_terminated_is_a_collision_and_truncated_is_the_step_limit():
    env = navfleet.make(world="train_room", set=["env.episode.max_steps=40"])
    rng = np.random.default_rng(1)
    seen_trunc = seen_term = False
    env.reset(seed=5)
    for _ in range(5000):
        _, _, term, trunc, info = env.step(int(rng.integers(5)))
        assert not (term and trunc)
        if term:
            assert info["collided"]
            seen_term = True
        if trunc:
            assert info["episode_steps"] == 40
            seen_trunc = True
        if term or trunc:
            env.reset()
    assert seen_term and seen_trunc
    assert info["collisions"] >= 1 and "targets_reached" in info


def test_info_counts_reached_targets():
    # A target right next to the start is reached by any action.
    env = navfleet.make(world="train_room", set=["env.episode.reach_distance=20.0"])
    env.reset(seed=1)
    _, r, _, _, info = env.step(2)
    assert info["reached"] and info["targets_reached"] == 1


def test_render_returns_an_rgb_frame_of_the_world():
    env = navfleet.make(world="dynamic_room", render_mode="rgb_array")
    env.reset(seed=2)
    f = env.render()
    assert f.shape == (400, 400, 3) and f.dtype == np.uint8
    # Not blank: walls, obstacles, robot and rays are drawn in several colours.
    assert len(np.unique(f.reshape(-1, 3), axis=0)) >= 4
    env.step(0)
    assert not np.array_equal(env.render(), f)
    assert navfleet.make(world="train_room").render() is None


def test_gymnasium_registry_makes_the_env():
    env = gymnasium.make("navfleet/Nav-v0", world="train_room", lidar="C3")
    obs, _ = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape


@pytest.mark.parametrize("kw,needle", [
    ({"world": "no_such_world"}, "no_such_world"),
    ({"lidar": "D9"}, "D9"),
    ({"set": ["env.lidar.max_range=-1"]}, "max_range"),
    ({"set": ["env.no_such_key=1"]}, "no_such_key"),
    ({"config": "/nonexistent/run.toml"}, "/nonexistent/run.toml"),
])
def test_bad_input_is_a_value_error_naming_it(kw, needle):
    with pytest.raises(ValueError, match=needle.replace(".", r"\.")):
        navfleet.make(**kw)


def test_out_of_range_action_is_an_error_not_a_clamp():
    env = navfleet.make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action 5 is out of range"):
        env.step(5)
    with pytest.raises(ValueError, match="action -1"):
        env.step(-1)


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        navfleet.make().step(0)


def test_a_spec_can_be_the_base_of_another():
    base = navfleet.spec(world="train_room", lidar="B4", set=["env.lidar.max_range=3.0"])
    moved = navfleet.spec(config=base, world="unseen_static")
    # The LiDAR (and its override) stays, the world changes.
    assert moved.obs_dim == base.obs_dim == 9
    assert moved.bounds()[1][0] == base.bounds()[1][0] == 3.0
    assert "unseen_static" in moved.label
    assert navfleet.make(config=base).observation_space.shape == (9,)


def test_a_map_a_world_file_and_a_world_set_make_envs(tmp_path):
    from conftest import ROOT, Watchdog, bin_dir

    # A map YAML named directly: a world of the map alone, starts from its free cells.
    office = navfleet.make(world=str(ROOT / "configs" / "maps" / "office.yaml"),
                           render_mode="rgb_array")
    check_env(office, skip_render_check=False)
    # The world file that names the same map (relative to itself) gives the same readings.
    world_file = navfleet.make(world=str(ROOT / "configs" / "worlds" / "office_map.toml"))
    a, _ = office.reset(seed=4)
    b, _ = world_file.reset(seed=4)
    assert np.array_equal(a, b)
    # A generated world set, by folder: every episode in one of its worlds.
    out = tmp_path / "set"
    code, _, err = Watchdog([str(bin_dir() / "launcher"), "worlds", "generate", "--count", "3",
                             "--seed", "2", "--out", str(out)], timeout=60).wait()
    assert code == 0, err
    env = navfleet.make(world=str(out))
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(300):
        obs, r, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        assert env.observation_space.contains(obs)
        if term or trunc:
            env.reset()
    # A map whose image is missing: a ValueError naming it.
    (tmp_path / "m.yaml").write_text("image: gone.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    with pytest.raises(ValueError, match="gone.pgm"):
        navfleet.make(world=str(tmp_path / "m.yaml"))


def test_continuous_commands_for_the_differential_drive():
    env = navfleet.make(world="train_room", set=[
        'env.robot.model={kind="diff_drive"}', "env.robot.radius=0.15",
        'env.robot.footprint={kind="disc"}'], continuous=True)
    assert isinstance(env.action_space, gymnasium.spaces.Box)
    assert env.action_space.shape == (2,)
    check_env(env)
    env.reset(seed=2)
    obs, r, term, trunc, info = env.step(np.array([0.4, -0.3], dtype=np.float32))
    assert env.observation_space.contains(obs)
    with pytest.raises(ValueError, match="outside the box"):
        env.step(np.array([5.0, 0.0]))
    with pytest.raises(ValueError, match="only a diff_drive robot"):
        navfleet.make(world="train_room", continuous=True)
