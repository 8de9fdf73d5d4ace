"""TorchRL transforms that build the observation of eq. 16 from the env's keys.

    observation = [sin theta, cos theta, dtheta, sin phi, cos phi, dphi, u_prev]

The raw keys (`state`, the measured angles, ...) stay in the tensordict. The order and width are the
contract of `rip_torchrl.interface.observation`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite
from torchrl.envs import CatTensors, Compose, Transform

from rip_torchrl.interface.observation import OBSERVATION_KEYS


class AngleSinCos(Transform):
    """Writes `sin_<key>` and `cos_<key>` for each angle key in `in_keys`."""

    def __init__(self, in_keys: Sequence[str] = ("arm_angle", "pendulum_angle")) -> None:
        in_keys = list(in_keys)
        out_keys = [f"{fn}_{key}" for key in in_keys for fn in ("sin", "cos")]
        super().__init__(in_keys=in_keys, out_keys=out_keys)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        for key in self.in_keys:
            angle = next_tensordict.get(key)
            next_tensordict.set(f"sin_{key}", torch.sin(angle))
            next_tensordict.set(f"cos_{key}", torch.cos(angle))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # The base Transform._reset does not call _call: without this the first
        # observation of an episode would miss its sin/cos entries.
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for key in self.in_keys:
            angle_spec = observation_spec[key]
            for fn in ("sin", "cos"):
                observation_spec[f"{fn}_{key}"] = Bounded(
                    -1.0, 1.0, angle_spec.shape, dtype=angle_spec.dtype, device=angle_spec.device
                )
        return observation_spec


def observation_transforms() -> Compose:
    """Sin/cos of both angles, then the eq. 16 vector under `observation` [..., 7]."""
    return Compose(
        AngleSinCos(),
        CatTensors(in_keys=list(OBSERVATION_KEYS), out_key="observation", del_keys=False, sort=False),
    )
