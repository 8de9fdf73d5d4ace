"""The rig's mirror symmetry, for augmenting a replay buffer's mini-batches.

Turning the whole rig around the motor axis maps (theta, phi, u) to (-theta, -phi, -u): the plant's equations
(any parameters, viscous friction, the armature current with the voltage) and every reward term (each even in
theta, phi, their rates and u) are unchanged, so a mirrored transition is one the plant could have produced,
with the same reward. Mirroring half of each mini-batch (`replay_buffer.mirror_fraction`) teaches the actor
the symmetry, where near upright a TD3 actor otherwise keeps a constant offset: u(0) != 0, and it balances
with the arm parked off centre. The encoders' truncation (floor) is the one part that is not exactly odd: half
a count.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from rip_torchrl.envs.rotary_pendulum import TRUE_STATE_KEYS
from rip_torchrl.interface.observation import OBSERVATION_KEYS

# Quantities that change sign under the mirror (the cosines do not).
ODD_KEYS = frozenset(
    ("sin_arm_angle", "arm_velocity", "sin_pendulum_angle", "pendulum_velocity", "previous_action", "current")
)
OBSERVATION_MIRROR = tuple(-1.0 if key in ODD_KEYS else 1.0 for key in OBSERVATION_KEYS)
# The env's `privileged` key: the true state, then parameter offsets and the latency, which the mirror keeps.
TRUE_STATE_MIRROR = tuple(-1.0 if key in ODD_KEYS else 1.0 for key in TRUE_STATE_KEYS)


def _signs(width: int, leading: tuple[float, ...], dtype: torch.dtype) -> torch.Tensor:
    signs = torch.ones(width, dtype=dtype)
    signs[: len(leading)] = torch.tensor(leading, dtype=dtype)
    return signs


def mirror_rows(batch: TensorDictBase, rows: torch.Tensor) -> TensorDictBase:
    """`batch` (transitions [..., n]) with the transitions where `rows` (bool, batch.shape) is true mirrored, in
    place: observation, action and privileged, now and next."""
    flip = rows.unsqueeze(-1)
    for key, leading in (("observation", OBSERVATION_MIRROR), ("privileged", TRUE_STATE_MIRROR)):
        for nested in ((key,), ("next", key)):
            if nested in batch.keys(include_nested=True):
                value = batch.get(nested)
                signs = _signs(value.shape[-1], leading, value.dtype)
                batch.set_(nested, torch.where(flip, value * signs, value))
    action = batch.get("action")
    batch.set_("action", torch.where(flip, -action, action))
    return batch


def mirror_fraction(batch: TensorDictBase, fraction: float, generator: torch.Generator | None = None) -> TensorDictBase:
    """`batch` with a random `fraction` of its transitions mirrored (in place)."""
    if fraction <= 0.0:
        return batch
    rows = torch.rand(batch.shape, generator=generator) < fraction
    return mirror_rows(batch, rows)
