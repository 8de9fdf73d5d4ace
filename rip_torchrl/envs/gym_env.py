"""Gymnasium adapter: `gymnasium.make("rip_torchrl/SwingUp-v0")`.

A thin wrapper over the TorchRL env with batch size () built from the default
Hydra config (or the given overrides), so dynamics, observation, reward and
reset are the same code, not a copy.

    gymnasium.make("rip_torchrl/SwingUp-v0", render_mode="rgb_array")
    gymnasium.make("rip_torchrl/SwingUp-v0", overrides=["plant=qube_servo2", "env=sim2real"])
    gymnasium.make("rip_torchrl/SwingUp-v0", compile_dynamics=True)   # ~4x faster steps after a compile
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.envs.rendering import PendulumDrawing
from rip_torchrl.interface.observation import OBSERVATION_DIM, OBSERVATION_KEYS


def observation_bounds(env) -> np.ndarray:
    """Finite bounds of eq. 16's observation [7]: sines, cosines and the previous action within 1, both
    velocities within the motor's no-load speed max_voltage / k_e (rad/s), which the back-EMF caps the arm
    at and no pendulum swing inside the arm's travel comes near."""
    motor = env.base_env.plant.motor
    speed = motor.max_voltage / motor.back_emf_constant
    bounds = {"arm_velocity": speed, "pendulum_velocity": speed}  # the rest: sines, cosines, the action
    return np.array([bounds.get(key, 1.0) for key in OBSERVATION_KEYS], dtype=np.float32)


class SwingUpEnv(gymnasium.Env):
    """Observation: float32 [7] of eq. 16; action: float32 [1] in [-1, 1]."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 - gymnasium's class-level convention

    def __init__(self, overrides: Sequence[str] = (), render_mode: str | None = None,
                 compile_dynamics: bool = False) -> None:  # fmt: skip
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode = {render_mode!r}: expected None or one of {self.metadata['render_modes']}")
        overrides = [*overrides, *(["env.compile_dynamics=true"] if compile_dynamics else [])]
        self._env = make_env(compose_config(overrides), batch_size=())
        high = observation_bounds(self._env)
        self.observation_space = gymnasium.spaces.Box(-high, high, (OBSERVATION_DIM,), dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.render_mode = render_mode
        self._drawing = None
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

    def render(self) -> np.ndarray | None:
        """rgb_array: the arm from above and the pendulum along it, uint8 [H, W, 3]."""
        if self.render_mode is None or self._tensordict is None:
            return None
        if self._drawing is None:
            plant = self._env.base_env.plant
            self._drawing = PendulumDrawing(plant.arm.length, plant.pendulum.length, plant.arm.limit, size=(6, 3))
        theta, phi = (float(value) for value in self._tensordict["state"][:2])
        self._drawing.draw(theta, phi)
        return self._drawing.rgb()

    @staticmethod
    def _observation(tensordict) -> np.ndarray:
        return tensordict["observation"].to(torch.float32).numpy().copy()

    @staticmethod
    def _info(tensordict) -> dict[str, Any]:
        return {"state": tensordict["state"].numpy().copy(), "voltage": float(tensordict["voltage"])}
