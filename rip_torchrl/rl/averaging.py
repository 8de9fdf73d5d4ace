"""`AveragedActor`: the policy that `rip-train` evaluates, checkpoints and ships."""

from __future__ import annotations

import copy

import torch
from torch import nn


def check_average_tau(tau: float) -> None:
    if not 0 < tau <= 1:
        raise ValueError(f"actor_average_tau = {tau}: must be in (0, 1]")


class AveragedActor:
    """A Polyak (exponential moving) average of the trained actor's weights.

    Ours, not the seed's: between two evaluations 5k frames apart the trained actor's success on
    the seed's resets swung by tens of percent (e.g. 98 %, 68 %, 100 %); its average over the last
    ~1/tau actor updates kept the gains and lost most of the swings (BENCHMARKS.md). The trained
    actor still collects the data and takes the gradient steps; this copy only follows it, by
    `w_avg <- w_avg + tau (w - w_avg)` after each actor update. `tau = 1` is the trained actor itself.
    """

    def __init__(self, actor: nn.Module, tau: float) -> None:
        check_average_tau(tau)
        self.tau = tau
        self.module = actor if tau == 1 else copy.deepcopy(actor)
        # (averaged, trained) parameter lists; None for tau 1, where there is nothing to follow
        self._pairs = None if tau == 1 else (list(self.module.parameters()), list(actor.parameters()))

    @torch.no_grad()
    def step(self) -> None:
        """Follow the trained actor by one actor update."""
        if self._pairs is not None:
            torch._foreach_lerp_(*self._pairs, self.tau)

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore a saved average. With tau 1 the module is the trained actor, whose weights come
        with the loss's state, so a saved average (of a run with tau < 1) must not replace them."""
        if self._pairs is not None:
            self.module.load_state_dict(state)
