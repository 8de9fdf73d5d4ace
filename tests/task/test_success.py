"""Table III success on hand-made trajectories: a swing-up held to the end, inside the arm travel."""

import math

import torch

from rip_torchrl.task.success import MIN_HOLD_STEPS, balanced_from, swing_up_success

STEPS = 1000


def _trajectory(pendulum_angle: torch.Tensor, arm_angle: float = 0.0) -> torch.Tensor:
    states = torch.zeros(STEPS, 5)
    states[:, 0] = arm_angle
    states[:, 1] = pendulum_angle
    return states


def _swing_up_at(step: int) -> torch.Tensor:
    """Hanging until `step`, upright (0.05 rad) from then on."""
    return torch.where(torch.arange(STEPS) < step, torch.tensor(math.pi), torch.tensor(0.05))


def test_a_swing_up_held_to_the_end_succeeds_and_balanced_from_finds_it():
    states = _trajectory(_swing_up_at(420))
    assert balanced_from(states).item() == 420
    assert swing_up_success(states).item()


def test_passing_through_upright_in_the_last_steps_is_not_a_success():
    states = _trajectory(_swing_up_at(STEPS - MIN_HOLD_STEPS + 1))
    assert balanced_from(states).item() == STEPS - MIN_HOLD_STEPS + 1
    assert not swing_up_success(states).item()
    assert swing_up_success(_trajectory(_swing_up_at(STEPS - MIN_HOLD_STEPS))).item()


def test_never_upright_or_arm_outside_its_travel_fails():
    assert balanced_from(_trajectory(torch.full((STEPS,), math.pi))).item() == STEPS
    assert not swing_up_success(_trajectory(torch.full((STEPS,), math.pi))).item()
    assert not swing_up_success(_trajectory(_swing_up_at(100), arm_angle=1.1)).item()


def test_upright_is_measured_on_the_wrapped_angle():
    # -2 pi + 0.05 is upright: the pendulum went round once.
    states = _trajectory(_swing_up_at(300) - 2 * math.pi * (torch.arange(STEPS) >= 300))
    assert swing_up_success(states).item()
