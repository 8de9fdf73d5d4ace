"""Per-episode domain randomization of the plant parameters."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from rip_torchrl.plant.dynamics import PHYSICAL_KEYS

# The joints whose bearings `coulomb_friction` gives a Coulomb friction, in the order of `sample_coulomb_friction`,
# and the torque each one's fraction is of: the motor's stall torque k_t V_max / R, the pendulum's m g l.
COULOMB_JOINTS = ("arm", "pendulum")


@dataclass(frozen=True)
class DomainRandomization:
    """Each episode scales every physical parameter by 1 + r (2 u - 1), u ~ U(0, 1).

    relative_range: r for every key of `PHYSICAL_KEYS` (0 = off);
    per_parameter: overrides by dotted key, e.g. {"pendulum.mass": 0.3};
    edge_weighted: u ~ Beta(1/2, 1/2) instead (the arcsine law, from the same single draw per
    parameter: u = (1 - cos(pi U)) / 2): the same range, a third of the draws in each outer
    quarter instead of a quarter, for training where the failures sit at the ends of the ranges.
    coulomb_friction: {joint: (low, high)}, a Coulomb friction torque per episode drawn uniformly from the range,
    for "arm" (bearing and motor brushes) as a fraction of the motor's stall torque k_t V_max / R and for
    "pendulum" (bearing and encoder shaft) as a fraction of its gravity torque m g l: the plant YAML has none
    (Table I models viscous friction only), and fractions let one preset serve rigs of any size.
    log_uniform_factor: {key: (low, high)}, that parameter times a factor drawn log-uniformly from the range
    instead of 1 + U(-r, r): for a value known only to a decade or two (the seed's inductance). It reuses the
    key's own uniform draw, so every other parameter draws the same numbers.
    log_uniform_share: the share of episodes whose `log_uniform_factor` keys draw that way; the others draw
    1 + U(-r, r) with the key's relative range (one draw decides both: its lowest 1 - share of [0, 1]).
    """

    relative_range: float = 0.0
    per_parameter: Mapping[str, float] = field(default_factory=dict)
    edge_weighted: bool = False
    coulomb_friction: Mapping[str, Sequence[float]] = field(default_factory=dict)
    log_uniform_factor: Mapping[str, Sequence[float]] = field(default_factory=dict)
    log_uniform_share: float = 1.0

    def __post_init__(self) -> None:
        for key, value in {"relative_range": self.relative_range, **self.per_parameter}.items():
            if key != "relative_range" and key not in PHYSICAL_KEYS:
                raise ValueError(
                    f"randomization.per_parameter: unknown key '{key}' (known: {', '.join(PHYSICAL_KEYS)})"
                )
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"randomization '{key}' = {value}: a relative range must be in [0, 1)")
        if not (math.isfinite(self.log_uniform_share) and 0.0 < self.log_uniform_share <= 1.0):
            raise ValueError(f"log_uniform_share = {self.log_uniform_share}: need 0 < share <= 1")
        for key, bounds in self.log_uniform_factor.items():
            if key not in PHYSICAL_KEYS:
                raise ValueError(f"log_uniform_factor: unknown key '{key}' (known: {', '.join(PHYSICAL_KEYS)})")
            values = _pair(bounds)
            if not (values is not None and 0.0 < values[0] <= values[1]):
                raise ValueError(f"log_uniform_factor.{key} = {_shown(bounds)}: need 0 < low <= high")
        for joint, bounds in self.coulomb_friction.items():
            if joint not in COULOMB_JOINTS:
                raise ValueError(f"coulomb_friction: unknown joint '{joint}' "
                                 f"(known: {', '.join(COULOMB_JOINTS)})")  # fmt: skip
            values = _pair(bounds)
            if not (values is not None and 0.0 <= values[0] <= values[1] < 1.0):
                scale = "the stall torque" if joint == "arm" else "m g l"
                raise ValueError(f"coulomb_friction.{joint} = {_shown(bounds)}: need 0 <= low <= high < 1 "
                                 f"(a fraction of {scale})")  # fmt: skip

    @property
    def ranges(self) -> Tensor:
        return torch.tensor(
            [self.per_parameter.get(key, self.relative_range) for key in PHYSICAL_KEYS], dtype=torch.float64
        )

    @property
    def enabled(self) -> bool:
        """Whether a reset draws the physical parameters."""
        return bool((self.ranges > 0).any()) or bool(self.log_uniform_factor)

    @property
    def draws_coulomb_friction(self) -> bool:
        return any(float(bounds[1]) > 0 for bounds in self.coulomb_friction.values())

    def sample_coulomb_friction(self, shape: torch.Size, generator: torch.Generator) -> Tensor:
        """Coulomb friction fractions [*shape, len(COULOMB_JOINTS)] (of each joint's torque scale, above), zero
        for a joint without a range."""
        bounds = [self.coulomb_friction.get(joint, (0.0, 0.0)) for joint in COULOMB_JOINTS]
        low, high = torch.tensor(bounds, dtype=torch.float64).unbind(-1)
        uniform = torch.rand((*shape, len(COULOMB_JOINTS)), generator=generator, dtype=torch.float64)
        return low + (high - low) * uniform

    def sample(self, nominal: Tensor, shape: torch.Size, generator: torch.Generator) -> Tensor:
        """Physical parameter vectors [*shape, P] around `nominal` [P]."""
        uniform = torch.rand((*shape, len(PHYSICAL_KEYS)), generator=generator, dtype=torch.float64)
        unit = -torch.cos(math.pi * uniform) if self.edge_weighted else 2.0 * uniform - 1.0  # in [-1, 1]
        scale = 1.0 + self.ranges * unit
        relative_share = 1.0 - self.log_uniform_share
        for key, (low, high) in self.log_uniform_factor.items():
            column = PHYSICAL_KEYS.index(key)
            fraction = 0.5 * (unit[..., column] + 1.0)  # the same draw, in [0, 1]
            log_fraction = (fraction - relative_share) / self.log_uniform_share
            log_scale = torch.exp(math.log(low) + log_fraction * (math.log(high) - math.log(low)))
            if relative_share > 0.0:
                relative_unit = 2.0 * fraction / relative_share - 1.0
                relative_scale = 1.0 + self.ranges[column] * relative_unit
                log_scale = torch.where(fraction < relative_share, relative_scale, log_scale)
            scale[..., column] = log_scale
        return nominal.to(torch.float64) * scale


def _shown(bounds) -> list | object:
    """A config value as the user wrote it: a list, or the one value."""
    return list(bounds) if isinstance(bounds, Sequence) and not isinstance(bounds, str) else bounds


def _pair(bounds) -> tuple[float, float] | None:
    """(low, high) of a config's two finite numbers, else None."""
    values = _shown(bounds)
    values = values if isinstance(values, list) else [values]
    if len(values) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        return None
    return float(values[0]), float(values[1])
