"""The C unit tests of the firmware core (firmware/tests/test_core.c) pass on the host and on the Cortex-M4
under QEMU, where the exit status comes back through semihosting."""

from __future__ import annotations

import re
import subprocess

import pytest

from tests.firmware.conftest import HARNESS_TIMEOUT, SEMIHOSTING, build_dir

SUMMARY = re.compile(r"core unit tests: (\d+) checks, (\d+) failures")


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
