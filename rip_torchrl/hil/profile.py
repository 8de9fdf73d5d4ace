"""Instructions per control step on the emulated Cortex-M4: a HIL episode under QEMU with the counting
plugin (firmware/tools/insn_count.c) between the firmware's trace points (firmware/core/rip_trace.h).

The count is of instructions, not cycles: on a Cortex-M4 most take one cycle, loads/stores and branches
two or three, a float division 14, so cycles are somewhat higher; the count is exact and the same on every
run, unlike any time measured under emulation.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import torch

from rip_torchrl.envs.rotary_pendulum import RotaryPendulumEnv
from rip_torchrl.hil.build import FIRMWARE_BUILD_DIR, run_make
from rip_torchrl.hil.loop import HilSession
from rip_torchrl.hil.qemu import QemuFirmware, instruction_counter_args, read_instruction_counts

PLUGIN = FIRMWARE_BUILD_DIR / "insn_count.so"


@dataclass(frozen=True)
class InstructionCounts:
    """Per control step: `step` the whole step (observation, policy, safety, ACTION and telemetry frames),
    `acting_step` the steps in RUN (the others skip the policy: FAULT after the arm left its travel),
    `policy` the rip_policy_act call alone."""

    step: list[int]
    acting_step: list[int]
    policy: list[int]


def count_instructions(elf: Path, env: RotaryPendulumEnv, initial_state: torch.Tensor, steps: int,
                       board: str = "qemu") -> InstructionCounts:  # fmt: skip
    """Run `steps` HIL steps of `board`'s image `elf` from `initial_state` with the plugin and return the counts."""
    run_make(["plugin"])
    with tempfile.TemporaryDirectory() as workdir:
        out = Path(workdir) / "counts.txt"
        with QemuFirmware(elf, extra_args=instruction_counter_args(elf, PLUGIN, out), board=board) as firmware:
            session = HilSession(firmware.link, firmware.ready, env)
            session.run_episode(initial_state, steps=steps, stop_on_termination=False)
        counts = read_instruction_counts(out)
    return InstructionCounts(step=counts["step"], acting_step=counts["acting_step"], policy=counts["policy"])
