import gymnasium as gym
import numpy as np
import pytest

import handfold.world  # noqa: F401  (registers the environment)
from handfold.world import ENV_ID, ClothFoldEnv


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID, initial_state="smooth", max_steps=2)
    yield e
    e.close()


def test_reset_and_step_follow_the_api(env):
    obs, info = env.reset(seed=1)
    assert obs["depth"].shape == (480, 640) and obs["depth"].dtype == np.float32
    assert obs["ir"].dtype == np.uint8 and obs["rgb"].shape == (480, 640, 3)
    assert env.observation_space.contains(obs)
    assert info["coverage"] == pytest.approx(1.0, abs=0.03)
    base = env.unwrapped.world
    u0, v0, size = base.camera.workspace_crop()
    centre = [u0 + size / 2, v0 + size / 2]
    obs, reward, terminated, truncated, info = env.step(np.array(centre + [centre[0] + 30, centre[1]]))
    assert set(info) >= {"coverage", "iou", "isc", "best_iou", "success", "grasp_width"}
    assert not terminated and not truncated and np.isfinite(reward)
    *_, truncated, _ = env.step(np.array(centre + centre))
    assert truncated


def test_reset_is_seeded():
    a = ClothFoldEnv(initial_state="crumpled")
    b = ClothFoldEnv(initial_state="crumpled")
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    assert np.array_equal(oa["depth"], ob["depth"])
    oc, _ = a.reset(seed=5)
    assert not np.array_equal(oa["depth"], oc["depth"])


@pytest.mark.parametrize(
    "action, message",
    [([np.nan, 1, 2, 3], "finite"), ([1, 2, 3], "4 finite"), ([-5, 10, 10, 10], "off the table"), ([10, 10, 10, 900], "off the table"), ([200, 200, 140, 200], "off the table")],
)
def test_bad_actions_are_refused_clearly(env, action, message):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(np.array(action, dtype=float))


def test_bad_construction_and_options():
    with pytest.raises(ValueError, match="initial_state"):
        ClothFoldEnv(initial_state="folded")
    with pytest.raises(ValueError, match="grasp"):
        ClothFoldEnv(grasp="huge")
    with pytest.raises(ValueError, match="unknown reset options"):
        ClothFoldEnv().reset(seed=0, options={"colour": "red"})


def test_off_table_points_name_the_value(world_factory):
    world = world_factory()
    with pytest.raises(ValueError, match=r"pick \[0\.3, 0\.0\] m lies off the table"):
        world.pick_and_place([0.3, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="grasp_width"):
        world.pick_and_place([0.0, 0.0], [0.01, 0.0], grasp_width=float("nan"))
    with pytest.raises(ValueError, match="outside the 640x480 image"):
        world.pick_and_place_pixels([700, 10], [10, 10])


def test_evaluation_configurations_repeat_approximately(world_factory):
    from handfold.world import evaluation_configuration

    world = world_factory()
    a = evaluation_configuration(world, 0, run=0).positions
    b = evaluation_configuration(world, 0, run=1).positions
    c = evaluation_configuration(world, 1, run=0).positions
    close = np.linalg.norm(a[:, :2] - b[:, :2], axis=1).mean()
    far = np.linalg.norm(a[:, :2] - c[:, :2], axis=1).mean()
    assert 0 < close < far
    with pytest.raises(ValueError, match="0, 1 or 2"):
        evaluation_configuration(world, 3, 0)


def test_gymnasiums_own_checker_passes():
    from gymnasium.utils.env_checker import check_env

    env = ClothFoldEnv(initial_state="smooth", max_steps=3)
    with pytest.warns(UserWarning, match="symmetric and normalized"):  # a pixel Box is what the paper acts in
        check_env(env, skip_render_check=True)


@pytest.mark.slow
def test_sampled_actions_are_all_legal_for_500_steps():
    """What a random agent or an RL library does: sample the space and step, resetting as told."""
    env = ClothFoldEnv(initial_state="crumpled", max_steps=25)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    low, high = env.action_space.low, env.action_space.high
    corners = np.array([[low[0], low[1], high[0], high[1]], [high[0], high[1], low[0], low[1]]])
    for k in range(500):
        action = corners[k] if k < len(corners) else env.action_space.sample()  # the bounds themselves too
        obs, reward, terminated, truncated, info = env.step(action)
        assert env.observation_space.contains(obs), k
        assert np.isfinite(reward) and np.all(np.isfinite(obs["depth"])), k
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()


def test_a_turned_camera_warns_that_its_action_space_is_only_a_bounding_box():
    from dataclasses import replace

    from handfold.world import WorldConfig

    config = WorldConfig()
    turned = replace(config, camera=replace(config.camera, yaw=0.3))
    with pytest.warns(UserWarning, match="box around the table's image"):
        env = ClothFoldEnv(initial_state="smooth", config=turned)
    straight = ClothFoldEnv(initial_state="smooth")
    assert np.all(env.action_space.low <= straight.action_space.low + 1e-3)  # the bounding box holds the table
