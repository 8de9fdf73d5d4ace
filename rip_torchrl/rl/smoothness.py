"""Action-smoothness regularization of a deterministic actor (CAPS, Mysore et al., ICRA 2021).

Without it TD3 learns a near bang-bang balance controller: the 350k-frame seed-1 actor's gain on the
pendulum angle is 740 V/rad at the median of its closed-loop states and 3,500 V/rad at the 99th
percentile (24 V for 0.007 rad); with the penalties, 50 and 410 V/rad. That swings up in the
ideal simulator but chatters on 2048-count encoders (56 % success against 98 %) and cannot be
quantized to int8 (99th-percentile action error 0.30). Two penalties on the actor loss limit the gain:

- spatial: ``mean (pi(s) - pi(s + eps))^2``, eps ~ N(0, diag(observation_std^2)): the action may
  change little within sensor-noise-sized balls around each replayed observation;
- temporal: ``mean (pi(s_t) - pi(s_{t+1}))^2`` over replayed transitions: consecutive actions
  stay close, which the reward's action-change term asks of the behaviour but not of the network.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn

from rip_torchrl.rl.agents import ALGORITHM_TABLE, AlgoConfig


def make_smoothness_penalty(algo: AlgoConfig, actor_network: nn.Module) -> Callable[[TensorDictBase], Tensor] | None:
    """`penalty(sample)`: the weighted smoothness terms for the actor loss; None when both weights are 0.

    `actor_network` maps an observation tensor [N, 7] to the action [N, 1] (the actor's module);
    `penalty(sample, act)` evaluates `act` in its place (the same network on other weights, e.g.
    through `torch.func.functional_call`).
    """
    spatial_weight, temporal_weight = algo.smoothness_spatial_weight, algo.smoothness_temporal_weight
    if spatial_weight == 0 and temporal_weight == 0:
        return None
    if ALGORITHM_TABLE[algo.name].stochastic_actor:
        raise ValueError("smoothness_*_weight: the smoothness penalties are for the deterministic actors (td3, ddpg)")
    observation_std = torch.tensor(algo.smoothness_observation_std, dtype=torch.float32)

    def penalty(sample: TensorDictBase, act: Callable[[Tensor], Tensor] = actor_network) -> Tensor:
        observation = sample["observation"]
        action = act(observation)
        total = observation.new_zeros(())
        if spatial_weight:
            perturbed = observation + torch.randn_like(observation) * observation_std
            total = total + spatial_weight * (act(perturbed) - action).pow(2).mean()
        if temporal_weight:
            next_action = act(sample["next", "observation"])
            total = total + temporal_weight * (next_action - action).pow(2).mean()
        return total

    return penalty
