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
    """Each episode scales every physical parameter by 1 + U(-r, r).

    relative_range: r for every key of `PHYSICAL_KEYS` (0 = off);
    per_parameter: overrides by dotted key, e.g. {"pendulum.mass": 0.3}.
    """

    relative_range: float = 0.0
    per_parameter: Mapping[str, float] = field(default_factory=dict)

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
        scale = 1.0 + self.ranges * (2.0 * uniform - 1.0)
        return nominal.to(torch.float64) * scale
