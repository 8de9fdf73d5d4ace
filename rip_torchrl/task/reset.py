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
    # A training curriculum, off by default: this fraction of episodes starts with the pendulum
    # near upright instead (phi ~ U(upright_pendulum_angle)), so the catch and the balance are
    # practised before the first swing-up reaches them.
    upright_fraction: float = 0.0
    upright_pendulum_angle: tuple[float, float] = (-0.3, 0.3)

    def __post_init__(self) -> None:
        for name in ("arm_angle", "pendulum_angle", "arm_velocity", "pendulum_velocity", "upright_pendulum_angle"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high)) or low > high:
                raise ValueError(f"reset.{name} = ({low}, {high}): need finite low <= high")
        if not 0.0 <= self.upright_fraction <= 1.0:
            raise ValueError(f"reset.upright_fraction = {self.upright_fraction}: must be in [0, 1]")
        upright_low, upright_high = self.upright_pendulum_angle
        seed_low, seed_high = self.pendulum_angle
        if self.upright_fraction > 0 and upright_low <= seed_high and seed_low <= upright_high:
            raise ValueError(
                f"reset.upright_pendulum_angle = {self.upright_pendulum_angle} overlaps reset.pendulum_angle = "
                f"{self.pendulum_angle}: curriculum starts must be told apart from the seed's"
            )

    def is_upright_start(self, initial_state: Tensor) -> Tensor:
        """Which initial states [..., 5] the curriculum drew (rather than the seed's reset), as a bool [...]."""
        if self.upright_fraction == 0:
            return torch.zeros(initial_state.shape[:-1], dtype=torch.bool)
        low, high = self.upright_pendulum_angle
        pendulum_angle = initial_state[..., 1]
        return (pendulum_angle >= low) & (pendulum_angle <= high)

    def sample(self, shape: torch.Size, generator: torch.Generator, dtype: torch.dtype) -> Tensor:
        """Initial states [*shape, 5]: [theta, phi, dtheta, dphi, current]."""
        ranges = (self.arm_angle, self.pendulum_angle, self.arm_velocity, self.pendulum_velocity)
        low = torch.tensor([r[0] for r in ranges], dtype=torch.float64)
        span = torch.tensor([r[1] - r[0] for r in ranges], dtype=torch.float64)
        uniform = torch.rand((*shape, 4), generator=generator, dtype=torch.float64)
        mechanical = low + span * uniform
        if self.upright_fraction > 0:
            # Drawn only when the curriculum is on, so the seed's reset keeps its random stream.
            draws = torch.rand((*shape, 2), generator=generator, dtype=torch.float64)
            upright_low, upright_high = self.upright_pendulum_angle
            upright_angle = upright_low + (upright_high - upright_low) * draws[..., 1]
            upright = draws[..., 0] < self.upright_fraction
            mechanical[..., 1] = torch.where(upright, upright_angle, mechanical[..., 1])
        current = torch.zeros((*shape, 1), dtype=torch.float64)
        return torch.cat((mechanical, current), dim=-1).to(dtype)
