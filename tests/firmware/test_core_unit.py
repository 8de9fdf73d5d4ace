"""The C unit tests of the firmware core (firmware/tests/test_core.c) pass on the host and on the Cortex-M4
under QEMU, where the exit status comes back through semihosting."""

from __future__ import annotations

import re
import subprocess

import pytest

from rip_torchrl.resources import FIRMWARE_BUILD_DIR
from tests.firmware.conftest import HARNESS_TIMEOUT, SEMIHOSTING, build_dir

SUMMARY = re.compile(r"core unit tests: (\d+) checks, (\d+) failures")
CLOCK_SUMMARY = re.compile(r"qemu clock: .* (\d+) backsteps, .* (\d+) failures")


@pytest.mark.parametrize("target", ["host", "qemu"])
@pytest.mark.parametrize("precision", ["f32", "q8"])
def test_core_unit_tests_pass(firmware_builds, target, precision):
    if target == "host":
        command = [str(build_dir("host", precision) / "test_core")]
    else:
        command = [*SEMIHOSTING, "-kernel", str(build_dir("qemu", precision) / "test_core.elf")]
    result = subprocess.run(command, capture_output=True, text=True, timeout=HARNESS_TIMEOUT)
    summary = SUMMARY.search(result.stdout)
    assert summary, f"no summary line from {' '.join(command)}:\n{result.stdout}{result.stderr}"
    checks, failures = map(int, summary.groups())
    print(f"{target} {precision}: {checks} checks, {failures} failures, exit {result.returncode}")
    assert failures == 0 and result.returncode == 0, result.stdout
    assert checks > 300, f"only {checks} checks ran"


def test_qemu_clock_is_monotonic(firmware_builds):
    """hal_time_us on the QEMU board never steps back across SysTick wraps and counts 1000 us per ms.

    A control step measures itself with it: a clock that stepped back 1 ms at a wrap (as the one built
    on SysTick's counter did under QEMU) made a straddling step look 4295 s long and latch DEADLINE."""
    image = FIRMWARE_BUILD_DIR / "qemu-clock" / "test_qemu_clock.elf"
    command = [*SEMIHOSTING, "-icount", "shift=0", "-kernel", str(image)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=HARNESS_TIMEOUT)
    print(result.stdout.strip())
    summary = CLOCK_SUMMARY.search(result.stdout)
    assert summary, f"no summary line from {' '.join(command)}:\n{result.stdout}{result.stderr}"
    backsteps, failures = map(int, summary.groups())
    assert backsteps == 0 and failures == 0 and result.returncode == 0, result.stdout
