"""Instructions per control step on the Cortex-M4 (QEMU, counting plugin): the whole step stays within
the 25,000-instruction goal for both policy builds. Instruction counts are deterministic; no time is measured."""

from __future__ import annotations

import pytest
import torch

from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.hil.build import image_path
from rip_torchrl.hil.constants import firmware_config
from rip_torchrl.hil.profile import count_instructions

STEPS = 60
STEP_GOAL = 25_000
OVERHEAD_BOUND = {"qemu": 5_000, "stm32f4": 6_500}  # instructions of a step outside rip_policy_act


@pytest.mark.parametrize(("board", "precision"), [("qemu", "f32"), ("qemu", "q8"), ("stm32f4", "q8")])
def test_control_step_within_the_instruction_goal(firmware_builds, board, precision):
    """The STM32 board's own image (in netduinoplus2) adds its UART ring and timer reads to the same core."""
    torch.set_num_threads(1)
    env = make_base_env(firmware_config(), seed=0)
    initial = torch.tensor([0.0, 3.0, 0.0, 0.0, 0.0])
    counts = count_instructions(image_path(board, precision), env, initial, STEPS, board=board)
    print(f"{board} {precision}: control step {min(counts.step)}-{max(counts.step)} instructions "
          f"(mean {sum(counts.step) / len(counts.step):.0f}), "
          f"rip_policy_act {min(counts.policy)}-{max(counts.policy)}, "
          f"{len(counts.step)} steps")  # fmt: skip
    assert len(counts.step) == STEPS and len(counts.policy) == STEPS
    assert max(counts.step) <= STEP_GOAL
    # The policy is the bulk of the step; the rest (observation, safety, two frames) is a few thousand. On
    # the STM32 board the frames go through its TX ring and the USART interrupt, which preempts the step.
    assert 0 < max(counts.acting_step) - max(counts.policy) < OVERHEAD_BOUND[board]
