"""`FusedSoftUpdate`: TorchRL's `SoftUpdate` (eq. 14) as one foreach lerp over every target parameter."""

from __future__ import annotations

import torch
from torchrl.objectives import SoftUpdate


class FusedSoftUpdate(SoftUpdate):
    """`SoftUpdate` whose `step` blends all targets in one `torch._foreach_lerp_` call.

    `SoftUpdate.step` looks each (source, target) pair up in a TensorDict and lerps it on its own;
    with these small networks that Python work, about 0.2 ms per actor update, was 5 % of a training
    step. The pairs are the same tensors the loss holds (a loaded checkpoint copies into them in
    place), so they are collected once. The state dict, `tau`/`eps` and the arithmetic are `SoftUpdate`'s.
    """

    _pairs: tuple[list[torch.Tensor], list[torch.Tensor]] | None = None

    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError("FusedSoftUpdate must be initialized (`init_()`) before calling step()")
        if self._pairs is None:
            sources, targets = [], []
            for key, source in self._sources.items(True, True):
                key = key if isinstance(key, tuple) else (key,)
                sources.append(source.data)
                targets.append(self._targets.get(("target_" + key[0], *key[1:])).data)
            self._pairs = (targets, sources)
        targets, sources = self._pairs
        torch._foreach_lerp_(targets, sources, 1.0 - self.eps)
