"""The gymnasium adapter is the TorchRL env with its default config, seen through gymnasium."""

import gymnasium
import numpy as np
import torch
from gymnasium.utils.env_checker import check_env

import rip_torchrl  # noqa: F401  (registers rip_torchrl/SwingUp-v0)
from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env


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
