"""Firmware footprint and cost: flash and RAM per image, instructions per control step and per
rip_policy_act on the Cortex-M4 (QEMU with the counting plugin firmware/tools/insn_count.c): the qemu board
on mps2-an386, and the stm32f4 board's own image on netduinoplus2 (its UART ring and interrupt included).

    python benchmarks/bench_firmware.py [--steps 200] [--update BENCHMARKS.md]

Instruction counts are exact and repeatable; the min-max spread is the data dependence of the step
(branches in the policy's activations, the velocity filter's first sample, the telemetry frame's bytes).
Only steps in RUN are reported: after the (random) policy drives the arm out, FAULT steps skip the policy.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import torch
from report import commit, replace_block, today

from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.hil.build import PRECISIONS, default_policy_dir, image_path, run_make
from rip_torchrl.hil.constants import firmware_config
from rip_torchrl.hil.profile import count_instructions

SIZE_LINE = re.compile(r"build/(\w+)-(f32|q8)/firmware\.elf: flash (\d+) B \(budget \d+\), RAM (\d+) B")
MACHINES = {
    "qemu": "QEMU 7.2 mps2-an386 (Cortex-M4F), instruction-count plugin",
    "stm32f4": "QEMU 7.2 netduinoplus2 (STM32F405, Cortex-M4F), instruction-count plugin",
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="HIL control steps measured per build")
    parser.add_argument("--update", type=Path, help="BENCHMARKS.md to rewrite")
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = default_policy_dir().name
    env = make_base_env(firmware_config(), seed=0)
    start = torch.tensor([0.2, 3.0, 0.0, 0.0, 0.0])
    rows = []
    for precision in PRECISIONS:
        output = run_make(["qemu", "stm32f4"], precision)
        for target, _, flash, ram in SIZE_LINE.findall(output):
            rows.append(f"| {target} image, {precision} policy ({policy}) | `make firmware` | flash {int(flash):,} B "
                        f"(goal <= 32,768), RAM {int(ram):,} B incl. 2 KB stack (goal <= 8,192) | arm-none-eabi-gcc "
                        f"12.2 | {today()} | {commit()} |")  # fmt: skip
        for board, machine in MACHINES.items():
            counts = count_instructions(image_path(board, precision), env, start, args.steps, board=board)
            for name, values, what in (
                ("step", counts.acting_step, "control step in RUN (observation, policy, safety, ACTION + TELEMETRY)"),
                ("policy", counts.policy, "rip_policy_act"),
            ):
                median = sorted(values)[len(values) // 2]
                goal = " (goal <= 25,000)" if name == "step" else ""
                rows.append(f"| {board} board: {what}, {precision} ({policy}) | `make bench-firmware` | {median:,} "
                            f"instructions ({min(values):,}-{max(values):,}), N={len(values)}{goal} | {machine} | "
                            f"{today()} | {commit()} |")  # fmt: skip
    print("\n".join(rows))
    if args.update:
        replace_block(args.update, "bench-firmware", rows)


if __name__ == "__main__":
    main()
