"""The reward of eq. 20 of the seed paper.

    r_k = P_k - (a1 theta^2 + a2 phi^2 + a3 dtheta^2 + a4 dphi^2
                 + a5 u_{k-1}^2 + a6 (u_{k-1} - u_{k-2})^2)

with phi wrapped to [-pi, pi) (0 upright), u the normalized action, and the
baseline P_k = `baseline` while |theta| <= theta_max and |dtheta| <= dtheta_max,
else 0 (eq. 19). In TorchRL terms the reward of a step uses the state it
reaches, the action it applied and the action of the step before.

Options beyond the paper: `upright_arm_angle`, `upright_arm_velocity`, `upright_pendulum_velocity`,
`upright_action` and `upright_action_change` add to a1, a3, a4, a5 and a6 in proportion to the gate
g(phi) = ((1 + cos phi) / 2)^4 (1 upright, 0.06 at pi/2, 0 hanging): costs that make a balance quiet and
centred, and its catch gentle, without taxing the swing-up's arm travel and full-voltage pumping.

`precision_bonus` = b adds b exp(-(phi / s_phi)^2 - (theta / s_theta)^2), with s_phi =
`precision_pendulum_angle` and s_theta = `precision_arm_angle` (rad): near upright the quadratic costs
vanish (0.2 phi^2 is 1.6e-5 per step at phi = 0.009 rad, far below what a critic resolves), so a slow
arm-pendulum oscillation of a few hundredths of a radian costs next to nothing; the bonus pays up to b per
step for a still pendulum over a centred arm, and its slope is largest at about s / sqrt(2).

`energy_shaping` = c adds c (Phi(s') - Phi(s)) with the
potential Phi = -|E| of the pendulum's normalized energy E (`plant.dynamics.pendulum_energy`,
0 at the upright energy, -2 hanging): potential-based shaping, whose sum over an episode
telescopes to c (Phi(s_T) - Phi(s_0)), so it rewards each swing's energy gain at once
instead of only when the pendulum finally rises, and leaves what a whole episode earns
nearly unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from rip_torchrl.plant.dynamics import Coefficients, pendulum_energy

UPRIGHT_GATE_POWER = 4  # g = ((1 + cos phi) / 2)^4: 1 upright, 0.78 at 0.5 rad, 0.06 at pi/2, 0 hanging


def wrap_angle(angle: Tensor) -> Tensor:
    """Angle wrapped to [-pi, pi) (rad)."""
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class RewardWeights:
    """Weights of eq. 20 and the baseline of eq. 19 (see `conf/reward/`)."""

    arm_angle: float  # a1 (1/rad^2)
    pendulum_angle: float  # a2 (1/rad^2)
    arm_velocity: float  # a3 (s^2/rad^2)
    pendulum_velocity: float  # a4 (s^2/rad^2)
    action: float  # a5
    action_change: float  # a6
    baseline: float = 1.0  # P_k when inside the bounds
    baseline_arm_angle: float = 5 * math.pi / 8  # theta_max (rad)
    baseline_arm_velocity: float = 30.0  # dtheta_max (rad/s)
    termination: float = 0.0  # added on the step that leaves the arm's hardware travel
    energy_shaping: float = 0.0  # c of the energy potential (module docstring); 0 = eq. 20 alone
    upright_arm_angle: float = 0.0  # added to a1 near upright, by the gate g(phi) (module docstring)
    upright_arm_velocity: float = 0.0  # added to a3 near upright
    upright_pendulum_velocity: float = 0.0  # added to a4 near upright
    upright_action: float = 0.0  # added to a5 near upright
    upright_action_change: float = 0.0  # added to a6 near upright
    precision_bonus: float = 0.0  # b of the precision bonus (module docstring); 0 = none
    precision_pendulum_angle: float = 0.02  # s_phi (rad)
    precision_arm_angle: float = 0.1  # s_theta (rad)

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not math.isfinite(value):
                raise ValueError(f"reward.{name} = {value}: must be finite")
        costs = ("arm_angle", "pendulum_angle", "arm_velocity", "pendulum_velocity", "action", "action_change")
        weights = ("energy_shaping", "upright_arm_angle", "upright_arm_velocity", "upright_pendulum_velocity",
                   "upright_action", "upright_action_change", "precision_bonus")  # fmt: skip
        for name in (*costs, *weights):
            if getattr(self, name) < 0:
                raise ValueError(f"reward.{name} = {getattr(self, name)}: a weight must be >= 0")
        for name in ("precision_pendulum_angle", "precision_arm_angle"):
            if getattr(self, name) <= 0:
                raise ValueError(f"reward.{name} = {getattr(self, name)}: a width must be > 0 (rad)")

    def hanging_value(self, gamma: float) -> float:
        """What a pendulum left hanging still under a centred arm earns for ever, discounted by `gamma`:
        (baseline - a2 pi^2) / (1 - gamma). Leaving the arm's travel ends the episode with `termination`
        and nothing after, so `termination` must stay below this, or crashing the arm is the better way out
        of the hanging cost for an agent that cannot swing up (at gamma 0.995 reward=default's -150 is not)."""
        return (self.baseline - self.pendulum_angle * math.pi**2) / (1.0 - gamma)


class SwingUpReward(nn.Module):
    """Eq. 20 as a batched module: inputs [..., 1] tensors, output [..., 1]."""

    def __init__(self, weights: RewardWeights) -> None:
        super().__init__()
        self.weights = weights

    def forward(
        self,
        state: Tensor,
        action: Tensor,
        previous_action: Tensor,
        terminated: Tensor,
        previous_state: Tensor | None = None,
        k: Coefficients | None = None,
    ) -> Tensor:
        """Reward for reaching `state` [..., 5] with `action` after `previous_action` ([..., 1]).

        The energy shaping (when its weight is not 0) needs the state the step left,
        `previous_state` [..., 5], and the plant's coefficients `k` (batch-shaped)."""
        w = self.weights
        theta, phi, dtheta, dphi = state[..., 0:1], state[..., 1:2], state[..., 2:3], state[..., 3:4]
        gate = ((1.0 + torch.cos(phi)) / 2.0) ** UPRIGHT_GATE_POWER
        phi = wrap_angle(phi)
        cost = (
            (w.arm_angle + w.upright_arm_angle * gate) * theta * theta
            + w.pendulum_angle * phi * phi
            + (w.arm_velocity + w.upright_arm_velocity * gate) * dtheta * dtheta
            + (w.pendulum_velocity + w.upright_pendulum_velocity * gate) * dphi * dphi
            + (w.action + w.upright_action * gate) * action * action
            + (w.action_change + w.upright_action_change * gate) * (action - previous_action) ** 2
        )
        inside = (theta.abs() <= w.baseline_arm_angle) & (dtheta.abs() <= w.baseline_arm_velocity)
        reward = w.baseline * inside.to(cost.dtype) - cost + w.termination * terminated.to(cost.dtype)
        if w.precision_bonus:
            closeness = (phi / w.precision_pendulum_angle) ** 2 + (theta / w.precision_arm_angle) ** 2
            reward = reward + w.precision_bonus * torch.exp(-closeness)
        if w.energy_shaping:
            if previous_state is None or k is None:
                raise ValueError("reward.energy_shaping needs the previous state and the plant's coefficients")
            reward = reward + w.energy_shaping * (self.potential(state, k) - self.potential(previous_state, k))
        return reward

    @staticmethod
    def potential(state: Tensor, k: Coefficients) -> Tensor:
        """Phi = -|E| [..., 1] of states [..., 5]: 0 at the upright energy, -2 hanging at rest."""
        k_column = Coefficients(*(value.unsqueeze(-1) for value in k))
        return -pendulum_energy(state[..., 1:2], state[..., 3:4], k_column).abs()
