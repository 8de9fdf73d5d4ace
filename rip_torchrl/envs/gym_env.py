"""Gymnasium adapter: `gymnasium.make("rip_torchrl/SwingUp-v0")`.

A thin wrapper over the TorchRL env with batch size () built from the default
Hydra config (or the given overrides), so dynamics, observation, reward and
reset are the same code, not a copy.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.interface.observation import OBSERVATION_DIM


class SwingUpEnv(gymnasium.Env):
    """Observation: float32 [7] of eq. 16; action: float32 [1] in [-1, 1]."""

    metadata = {"render_modes": []}  # noqa: RUF012 - gymnasium's class-level convention

    def __init__(self, overrides: Sequence[str] = ()) -> None:
        self._env = make_env(compose_config(overrides), batch_size=())
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (OBSERVATION_DIM,), dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self._tensordict = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(seed)
        self._tensordict = self._env.reset()
        return self._observation(self._tensordict), self._info(self._tensordict)

    def step(self, action):
        if self._tensordict is None:
            raise RuntimeError("SwingUpEnv.step called before reset")
        action = torch.as_tensor(np.asarray(action, dtype=np.float32).reshape(1))
        self._tensordict["action"] = action.to(self._env.action_spec.dtype)
        stepped = self._env.step(self._tensordict)
        next_td = stepped["next"]
        self._tensordict = next_td
        return (
            self._observation(next_td),
            float(next_td["reward"]),
            bool(next_td["terminated"]),
            bool(next_td["truncated"]),
            self._info(next_td),
        )

    @staticmethod
    def _observation(tensordict) -> np.ndarray:
        return tensordict["observation"].to(torch.float32).numpy().copy()

    @staticmethod
    def _info(tensordict) -> dict[str, Any]:
        return {"state": tensordict["state"].numpy().copy(), "voltage": float(tensordict["voltage"])}
