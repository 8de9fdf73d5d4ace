"""Initial-state distribution: by default the seed paper's `localResetFcn`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor


def _check_range(key: str, bounds: tuple[float, float]) -> None:
    low, high = bounds
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise ValueError(f"{key} = ({low}, {high}): need finite low <= high")


def _uniform(ranges: tuple[tuple[float, float], ...], shape: torch.Size, generator: torch.Generator) -> Tensor:
    """[*shape, len(ranges)] float64 draws, component i ~ U(ranges[i])."""
    low = torch.tensor([r[0] for r in ranges], dtype=torch.float64)
    span = torch.tensor([r[1] - r[0] for r in ranges], dtype=torch.float64)
    return low + span * torch.rand((*shape, len(ranges)), generator=generator, dtype=torch.float64)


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
            _check_range(f"reset.{name}", getattr(self, name))

    def sample(self, shape: torch.Size, generator: torch.Generator, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
        """(initial states [*shape, 5]: [theta, phi, dtheta, dphi, current], which of them a training
        curriculum drew: bool [*shape], none here). The env writes the second as `curriculum_start`."""
        ranges = (self.arm_angle, self.pendulum_angle, self.arm_velocity, self.pendulum_velocity)
        mechanical = _uniform(ranges, shape, generator)
        current = torch.zeros((*shape, 1), dtype=torch.float64)
        return torch.cat((mechanical, current), dim=-1).to(dtype), torch.zeros(shape, dtype=torch.bool)


@dataclass(frozen=True)
class UprightCurriculum:
    """A training reset: `fraction` of the episodes start near upright, the others from `base`.

    Ours, not the seed's: with only hanging starts, the catch and the balance are first met
    when a swing-up reaches them; starts at phi ~ U(pendulum_angle) let the critic learn them
    from the start. The velocities ~ U(arm_velocity), U(pendulum_velocity) (rad/s) make them
    catches as well: a swing-up arrives at upright still moving, and starts at rest never
    showed the critic that.
    """

    base: ResetDistribution
    fraction: float
    pendulum_angle: tuple[float, float] = (-0.3, 0.3)
    arm_velocity: tuple[float, float] = (0.0, 0.0)
    pendulum_velocity: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"upright_start_fraction = {self.fraction}: must be in [0, 1]")
        for name in ("pendulum_angle", "arm_velocity", "pendulum_velocity"):
            _check_range(f"upright_start_{name}", getattr(self, name))
        low, high = self.pendulum_angle
        base_low, base_high = self.base.pendulum_angle
        if self.fraction > 0 and low <= base_high and base_low <= high:
            raise ValueError(
                f"upright_start_pendulum_angle = ({low}, {high}) overlaps reset.pendulum_angle = "
                f"({base_low}, {base_high}): the curriculum's starts must be told apart from the seed's"
            )

    def sample(self, shape: torch.Size, generator: torch.Generator, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
        """(initial states [*shape, 5], which of them start near upright: bool [*shape]), as
        `ResetDistribution.sample`."""
        states, from_curriculum = self.base.sample(shape, generator, dtype)
        if self.fraction == 0:
            return states, from_curriculum  # no extra draws: the seed's reset keeps its random stream
        draws = torch.rand((*shape, 2), generator=generator, dtype=torch.float64)
        low, high = self.pendulum_angle
        upright_angle = (low + (high - low) * draws[..., 1]).to(dtype)
        upright = draws[..., 0] < self.fraction
        states[..., 1] = torch.where(upright, upright_angle, states[..., 1])
        ranges = (self.arm_velocity, self.pendulum_velocity)
        if any(high > low for low, high in ranges):  # at rest: no extra draws, the same stream as before
            velocities = _uniform(ranges, shape, generator).to(dtype)
            states[..., 2:4] = torch.where(upright.unsqueeze(-1), velocities, states[..., 2:4])
        return states, from_curriculum | upright
