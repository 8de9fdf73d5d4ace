"""`make_env`: the TorchRL environment from a Hydra config (plant, reward and env groups)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from omegaconf import DictConfig
from torchrl.envs import TransformedEnv

from rip_torchrl.config import ConfigError, build_dataclass, check_known_keys, plant_of, to_mapping
from rip_torchrl.envs.rotary_pendulum import RotaryPendulumEnv
from rip_torchrl.envs.transforms import observation_transforms
from rip_torchrl.plant.sensors import SensorModel
from rip_torchrl.task.randomization import DomainRandomization
from rip_torchrl.task.reset import ResetDistribution
from rip_torchrl.task.reward import RewardWeights

_DTYPES = {"float32": torch.float32, "float64": torch.float64}
_SCALAR_OPTIONS = ("period", "episode_time", "substeps", "motor_model", "compile_dynamics", "action_delay")


def make_base_env(cfg: DictConfig, batch_size: Sequence[int] = (), seed: int | None = None) -> RotaryPendulumEnv:
    """The untransformed env from `cfg.plant`, `cfg.reward` and `cfg.env`."""
    plant = plant_of(cfg)
    reward = build_dataclass(RewardWeights, cfg.reward, "reward")
    env_cfg = to_mapping(cfg.env)
    check_known_keys("env", env_cfg, {*_SCALAR_OPTIONS, "dtype", "reset", "sensors", "randomization", "latency"})
    dtype_name = env_cfg.get("dtype", "float32")
    if dtype_name not in _DTYPES:
        raise ConfigError(f"env.dtype = {dtype_name!r}: expected one of {', '.join(_DTYPES)}")
    try:
        return RotaryPendulumEnv(
            plant,
            reward,
            batch_size=tuple(batch_size),
            reset=build_dataclass(ResetDistribution, env_cfg.get("reset", {}), "env.reset"),
            sensors=build_dataclass(SensorModel, env_cfg.get("sensors", {}), "env.sensors"),
            randomization=build_dataclass(DomainRandomization, env_cfg.get("randomization", {}), "env.randomization"),
            dtype=_DTYPES[dtype_name],
            seed=seed,
            latency=tuple(env_cfg.get("latency", (0.0, 0.0))),
            **{key: env_cfg[key] for key in _SCALAR_OPTIONS if key in env_cfg},
        )
    except (TypeError, ValueError) as error:
        if isinstance(error, ConfigError):
            raise
        raise ConfigError(f"env: {error}") from None


def episode_steps(cfg: DictConfig) -> int:
    """Steps per episode of the env `cfg` describes, without building it."""
    env_cfg = to_mapping(cfg.env)
    try:
        return RotaryPendulumEnv.episode_steps(env_cfg.get("episode_time", 5.0), env_cfg.get("period", 0.005))
    except (TypeError, ValueError) as error:
        raise ConfigError(f"env: {error}") from None


def make_env(cfg: DictConfig, batch_size: Sequence[int] = (), seed: int | None = None) -> TransformedEnv:
    """The env with the eq. 16 observation under `observation`."""
    return TransformedEnv(make_base_env(cfg, batch_size=batch_size, seed=seed), observation_transforms())
