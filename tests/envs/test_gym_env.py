"""The gymnasium adapter is the TorchRL env with its default config, seen through gymnasium."""

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import rip_torchrl  # noqa: F401  (registers rip_torchrl/SwingUp-v0)
from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.envs.gym_env import SwingUpEnv


def test_gymnasium_env_checker_passes():
    check_env(gymnasium.make("rip_torchrl/SwingUp-v0").unwrapped, skip_render_check=True)


def test_same_observations_and_rewards_as_the_torchrl_env():
    gym_env = gymnasium.make("rip_torchrl/SwingUp-v0")
    observation, _ = gym_env.reset(seed=11)
    torchrl_env = make_env(compose_config(), batch_size=(), seed=11)
    td = torchrl_env.reset()
    np.testing.assert_array_equal(observation, td["observation"].numpy())
    actions = np.random.default_rng(0).uniform(-1, 1, size=(300, 1)).astype(np.float32)
    for action in actions:
        observation, reward, terminated, truncated, _ = gym_env.step(action)
        td["action"] = torch.from_numpy(action)
        td = torchrl_env.step(td)["next"]
        np.testing.assert_array_equal(observation, td["observation"].numpy())
        assert reward == td["reward"].item()
        assert terminated == td["terminated"].item() and truncated == td["truncated"].item()
        if terminated or truncated:
            break


def test_registered_episode_length_is_the_envs_and_the_bounds_are_finite():
    env = gymnasium.make("rip_torchrl/SwingUp-v0")
    assert env.spec.max_episode_steps == env.unwrapped._env.base_env.max_steps
    space = env.observation_space
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    observation, _ = env.reset(seed=0)
    for action in np.random.default_rng(1).uniform(-1, 1, size=(400, 1)).astype(np.float32):
        observation, _, terminated, truncated, _ = env.step(action)
        assert space.contains(observation)
        if terminated or truncated:
            break


def test_rgb_array_render_draws_the_current_state():
    env = gymnasium.make("rip_torchrl/SwingUp-v0", render_mode="rgb_array")
    env.reset(seed=0)
    hanging = env.render()
    assert hanging.dtype == np.uint8 and hanging.ndim == 3 and hanging.shape[2] == 3
    for _ in range(60):
        env.step(np.ones(1, dtype=np.float32))
    assert (env.render() != hanging).any(), "the arm moved: the picture changes"
    with pytest.raises(ValueError, match="render_mode = 'ansi'"):
        SwingUpEnv(render_mode="ansi")
