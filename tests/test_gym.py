"""The four environments through gymnasium: registered ids, the official env checker."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import qantara.envs  # noqa: F401  (registers the gymnasium ids)

IDS = [
    "qantara/TwoRoom-v0",
    "qantara/PushT-v0",
    "qantara/PushTFixed-v0",
    "qantara/ReacherHard-v0",
    "qantara/CubeSingle-v0",
]


@pytest.mark.parametrize("gym_id", IDS)
def test_gym_make_builds_each_env_and_the_env_checker_passes(gym_id):
    env = gym.make(gym_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its advice on unbounded proprio boxes
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert "is_success" in info and obs["pixels"].dtype == np.uint8
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(info["is_success"], bool) and reward == float(info["is_success"])
    frame = env.render()
    assert frame.shape == obs["pixels"].shape and frame.dtype == np.uint8
    (ours,) = [n for n in qantara.envs.names() if qantara.envs.spec(n).gym_id == gym_id]
    assert env.spec.max_episode_steps == qantara.envs.spec(ours).episode_steps
    env.close()


def test_a_render_mode_other_than_rgb_array_is_refused():
    from qantara.errors import ConfigError

    with pytest.raises(ConfigError, match="render_mode"):
        qantara.envs.make("tworoom", render_mode="human")


@pytest.mark.parametrize("name", ["tworoom", "pusht", "reacher", "cube"])
def test_a_reset_samples_a_goal_and_success_terminates_the_episode(name):
    env = qantara.envs.make(name, render_pixels=False) if name != "tworoom" else None
    env = env or qantara.envs.make(name)
    for seed in range(3):  # never the start pose: not solved at reset
        _, info = env.reset(seed=seed)
        assert not info["is_success"]
    env.set_goal_state(env.get_state())  # the goal where the agent already is
    _, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
    assert terminated and info["is_success"] and reward == 1.0 and not truncated
