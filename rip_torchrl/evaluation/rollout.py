"""Seeded batched episodes: one TorchRL rollout of N episodes, recorded as time-major trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.envs import TransformedEnv

from rip_torchrl.evaluation.metrics import ARM_TRAVEL, episode_metrics, valid_from_done
from rip_torchrl.evaluation.policies import Policy, PolicyError


@dataclass(frozen=True)
class Trajectories:
    """N episodes of T steps at period Ts (s).

    states [N, T+1, 5]: true plant state [theta, phi, dtheta, dphi, current] at t = k Ts, k = 0..T;
    observations [N, T, 7]: what the policy read at step k (eq. 16, from the sensors);
    actions [N, T]: its normalized action; voltages [N, T]: the voltage applied during step k (V);
    valid [N, T+1]: the states that belong to the episode;
    terminated [N]: the episode ended early because the arm left its hardware travel;
    rewards [N, T]: the env's reward of step k (None where no env computed one: recordings, HIL).
    """

    period: float
    states: Tensor
    observations: Tensor
    actions: Tensor
    voltages: Tensor
    valid: Tensor
    terminated: Tensor
    rewards: Tensor | None = None

    @property
    def returns(self) -> Tensor:
        """[N]: each episode's return, its rewards up to the step that ended it."""
        if self.rewards is None:
            raise ValueError("these trajectories carry no rewards (a recording or a HIL run)")
        return (self.rewards * self.valid[:, 1:]).sum(-1)

    @property
    def time(self) -> Tensor:
        """t = k Ts (s) of each state, [T+1]."""
        return torch.arange(self.states.shape[-2], dtype=torch.float64) * self.period

    def metrics(self, arm_travel: float = ARM_TRAVEL) -> dict[str, Tensor]:
        """`metrics.episode_metrics` of these episodes, one value per episode."""
        return episode_metrics(
            self.states, self.voltages, self.period, self.valid, self.terminated, arm_travel=arm_travel
        )


def run_episodes(env: TransformedEnv, policy: Policy, seed: int | Sequence[int]) -> Trajectories:
    """One episode per env row from the resets drawn with `seed`, `policy` acting each step. With a sequence of
    seeds the rows are as many equal blocks, block b drawn as an env of its size seeded `seed[b]` would
    (`RotaryPendulumEnv.seed_blocks`)."""

    def act(tensordict: TensorDictBase) -> TensorDictBase:
        action = policy(tensordict).to(env.action_spec.dtype)
        finite = torch.isfinite(action).reshape(action.shape[0], -1).all(-1)
        if not bool(finite.all()):
            step = int(tensordict["step_count"].reshape(-1)[~finite][0])
            raise PolicyError(f"{policy.name}: returned a non-finite action at step {step} "
                              f"({int((~finite).sum())} of {finite.numel()} episodes)")  # fmt: skip
        tensordict["action"] = action
        return tensordict

    if isinstance(seed, int):
        env.set_seed(seed)
    else:
        env.base_env.seed_blocks(seed)
    base = env.base_env
    with torch.no_grad():
        rollout = env.rollout(base.max_steps, act, break_when_any_done=False)
    states = torch.cat((rollout["state"][:, :1], rollout["next", "state"]), dim=1)
    valid = valid_from_done(rollout["next", "done"].squeeze(-1))
    terminated = (rollout["next", "terminated"].squeeze(-1) & valid[:, :-1]).any(-1)
    return Trajectories(
        period=base.period,
        states=states,
        observations=rollout["observation"],
        actions=rollout["action"].squeeze(-1),
        voltages=rollout["next", "voltage"].squeeze(-1),
        valid=valid,
        terminated=terminated,
        rewards=rollout["next", "reward"].squeeze(-1),
    )
