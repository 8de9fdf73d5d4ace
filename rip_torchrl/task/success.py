"""The success criterion of the paper's Table III, on batched trajectories."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from rip_torchrl.task.reward import wrap_angle

UPRIGHT_THRESHOLD = 0.2  # rad: |phi| below this counts as balanced (Table III)
MIN_HOLD_STEPS = 200  # Table III's swing-up holds |phi| < 0.2 rad for at least 1 s: 200 steps at Ts = 5 ms


def balanced_from(states: Tensor, threshold: float = UPRIGHT_THRESHOLD) -> Tensor:
    """Per trajectory ([..., T, 5] states) the first step index from which |phi| < threshold
    holds to the end, or T if it never does (shape [...])."""
    upright = wrap_angle(states[..., 1]).abs() < threshold
    holds_to_end = torch.flip(torch.cummin(torch.flip(upright.int(), [-1]), dim=-1).values, [-1]).bool()
    steps = states.shape[-2]
    first = holds_to_end.int().argmax(dim=-1)
    return torch.where(holds_to_end[..., -1], first, torch.full_like(first, steps))


def swing_up_success(states: Tensor, arm_limit: float = math.pi / 3, min_hold_steps: int = MIN_HOLD_STEPS) -> Tensor:
    """True where the pendulum stays balanced for the last `min_hold_steps` steps or more (a swing-up
    held to the end) and the arm never left +-arm_limit ([..., T, 5] -> [...]).

    A pendulum that merely passes through upright at the end does not count. `rip-eval` is stricter
    still: it also fails an episode that fell after its first 1 s hold and was caught again.
    """
    balanced = balanced_from(states) <= states.shape[-2] - min_hold_steps
    arm_inside = states[..., 0].abs().amax(dim=-1) <= arm_limit
    return balanced & arm_inside
