"""Firmware builds for the tests: host binaries and QEMU images of the core, both policy precisions."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from rip_torchrl.hil.build import PRECISIONS, default_policy_dir, run_make
from rip_torchrl.hil.qemu import MACHINES, QEMU_BINARY
from rip_torchrl.resources import FIRMWARE_BUILD_DIR

SEMIHOSTING = [QEMU_BINARY, "-machine", MACHINES["qemu"][0], "-nographic", "-monitor", "none", "-serial", "null",
               "-semihosting-config", "enable=on,target=native"]  # fmt: skip
HARNESS_TIMEOUT = 300  # s: a guard against a hung emulator, not a measurement


@pytest.fixture(scope="session")
def firmware_builds() -> dict[str, str]:
    """Build output (with the flash/RAM lines) per precision; images under firmware/build/<target>-<precision>."""
    images = ["build/host-{p}/test_core", "build/qemu-{p}/test_core.elf", "build/qemu-clock/test_qemu_clock.elf"]
    goals = ["qemu", "stm32f4", "harnesses", "plugin", *images]
    return {p: run_make([goal.format(p=p) for goal in goals], precision=p) for p in PRECISIONS}


@pytest.fixture(scope="session")
def policy_dir(firmware_builds) -> Path:
    return default_policy_dir()


def build_dir(target: str, precision: str) -> Path:
    return FIRMWARE_BUILD_DIR / f"{target}-{precision}"


def run_harness(target: str, precision: str, mode: int, vectors: np.ndarray, workdir: Path) -> bytes:
    """Run tests/harness.c on `target` ('host' or 'qemu') with `vectors` and return its output file."""
    workdir.mkdir(parents=True, exist_ok=True)
    header = np.array([mode, len(vectors)], dtype="<u4").tobytes()
    (workdir / "harness_input.bin").write_bytes(header + np.ascontiguousarray(vectors).tobytes())
    if target == "host":
        command = [str(build_dir("host", precision) / "harness")]
    else:
        command = [*SEMIHOSTING, "-kernel", str(build_dir("qemu", precision) / "harness.elf")]
    result = subprocess.run(command, cwd=workdir, capture_output=True, text=True, timeout=HARNESS_TIMEOUT)
    assert result.returncode == 0, f"{' '.join(command)}: exit {result.returncode}\n{result.stdout}{result.stderr}"
    return (workdir / "harness_output.bin").read_bytes()
