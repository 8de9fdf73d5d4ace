"""TorchRL and gymnasium adapters over the plant and the task."""

from rip_torchrl.envs.factory import make_env
from rip_torchrl.envs.rotary_pendulum import RotaryPendulumEnv
from rip_torchrl.envs.transforms import AngleSinCos, observation_transforms
from rip_torchrl.interface.observation import OBSERVATION_KEYS

__all__ = ["OBSERVATION_KEYS", "AngleSinCos", "RotaryPendulumEnv", "make_env", "observation_transforms"]
