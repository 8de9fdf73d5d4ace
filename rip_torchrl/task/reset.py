"""Initial-state distribution: by default the seed paper's `localResetFcn`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class ResetDistribution:
    """Uniform ranges (low, high) for each initial state component; current starts at 0 A.

    The defaults are the seed's reset function: theta ~ U(-pi/4, pi/4),
    phi ~ U(pi - pi/4, pi + pi/4) (hanging, +-45 deg), zero velocities.
    """

    arm_angle: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    pendulum_angle: tuple[float, float] = (math.pi - math.pi / 4, math.pi + math.pi / 4)
    arm_velocity: tuple[float, float] = (0.0, 0.0)
    pendulum_velocity: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("arm_angle", "pendulum_angle", "arm_velocity", "pendulum_velocity"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high)) or low > high:
                raise ValueError(f"reset.{name} = ({low}, {high}): need finite low <= high")

    def sample(self, shape: torch.Size, generator: torch.Generator, dtype: torch.dtype) -> Tensor:
        """Initial states [*shape, 5]: [theta, phi, dtheta, dphi, current]."""
        ranges = (self.arm_angle, self.pendulum_angle, self.arm_velocity, self.pendulum_velocity)
        low = torch.tensor([r[0] for r in ranges], dtype=torch.float64)
        span = torch.tensor([r[1] - r[0] for r in ranges], dtype=torch.float64)
        uniform = torch.rand((*shape, 4), generator=generator, dtype=torch.float64)
        mechanical = low + span * uniform
        current = torch.zeros((*shape, 1), dtype=torch.float64)
        return torch.cat((mechanical, current), dim=-1).to(dtype)
