"""Per-episode domain randomization of the plant parameters."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import torch
from torch import Tensor

from rip_torchrl.plant.dynamics import PHYSICAL_KEYS


@dataclass(frozen=True)
class DomainRandomization:
    """Each episode scales every physical parameter by 1 + r (2 u - 1), u ~ U(0, 1).

    relative_range: r for every key of `PHYSICAL_KEYS` (0 = off);
    per_parameter: overrides by dotted key, e.g. {"pendulum.mass": 0.3};
    edge_weighted: u ~ Beta(1/2, 1/2) instead (the arcsine law, from the same single draw per
    parameter: u = (1 - cos(pi U)) / 2): the same range, a third of the draws in each outer
    quarter instead of a quarter, for training where the failures sit at the ends of the ranges.
    """

    relative_range: float = 0.0
    per_parameter: Mapping[str, float] = field(default_factory=dict)
    edge_weighted: bool = False

    def __post_init__(self) -> None:
        for key, value in {"relative_range": self.relative_range, **self.per_parameter}.items():
            if key != "relative_range" and key not in PHYSICAL_KEYS:
                raise ValueError(
                    f"randomization.per_parameter: unknown key '{key}' (known: {', '.join(PHYSICAL_KEYS)})"
                )
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"randomization '{key}' = {value}: a relative range must be in [0, 1)")

    @property
    def ranges(self) -> Tensor:
        return torch.tensor(
            [self.per_parameter.get(key, self.relative_range) for key in PHYSICAL_KEYS], dtype=torch.float64
        )

    @property
    def enabled(self) -> bool:
        return bool((self.ranges > 0).any())

    def sample(self, nominal: Tensor, shape: torch.Size, generator: torch.Generator) -> Tensor:
        """Physical parameter vectors [*shape, P] around `nominal` [P]."""
        uniform = torch.rand((*shape, len(PHYSICAL_KEYS)), generator=generator, dtype=torch.float64)
        unit = -torch.cos(math.pi * uniform) if self.edge_weighted else 2.0 * uniform - 1.0  # in [-1, 1]
        scale = 1.0 + self.ranges * unit
        return nominal.to(torch.float64) * scale
