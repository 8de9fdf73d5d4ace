"""Building firmware images from Python (rip-flash, rip-hil, the tests): `make -C firmware` with the
precision, policy directory and config overrides as make variables."""

from __future__ import annotations

import fcntl
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from rip_torchrl.errors import RipError
from rip_torchrl.hil.constants import firmware_config
from rip_torchrl.resources import (
    CONFIG_DIR,
    FIRMWARE_BUILD_DIR,
    FIRMWARE_DIR,
    IS_CHECKOUT,
    PACKAGE_DIR,
    REFERENCE_POLICY_DIR,
    reference_policy_dir,
)

TARGETS = ("qemu", "stm32f4")
PRECISIONS = ("f32", "q8")


class BuildError(RipError, RuntimeError):
    """The toolchain is missing or `make` failed."""


def make_command(
    goals: Sequence[str],
    precision: str = "f32",
    policy_dir: Path | None = None,
    config: Sequence[str] = (),
    encoder_signs: tuple[int, int] = (1, 1),
) -> list[str]:
    """The exact `make` command line (run from anywhere: it uses -C). `encoder_signs` (arm, pendulum), each
    1 or -1, count an stm32f4 board's encoders the other way (a reversed channel, docs/hardware.md)."""
    if any(sign not in (1, -1) for sign in encoder_signs):
        raise BuildError(f"encoder signs = {encoder_signs}: each must be 1 or -1")
    if precision not in PRECISIONS:
        raise BuildError(f"precision = {precision!r}: expected one of {', '.join(PRECISIONS)}")
    command = ["make", "--no-print-directory", "-C", str(FIRMWARE_DIR), f"PRECISION={precision}"]
    command.append(f"PYTHON={sys.executable}")
    if not IS_CHECKOUT:  # an installed package: its firmware/ is a copy apart from the code, built in a cache
        command += [f"BUILD={FIRMWARE_BUILD_DIR}", f"PACKAGE_DIR={PACKAGE_DIR}", f"CONFIG_DIR={CONFIG_DIR}"]
    if policy_dir is None:
        policy_dir = shipped_policy_dir_of(config)
    if policy_dir is not None:
        if any(character.isspace() for character in str(Path(policy_dir).resolve())):
            raise BuildError(f"policy_dir = {policy_dir}: make cannot build from a path with spaces; copy the "
                             "export to a path without them")  # fmt: skip
        if not (Path(policy_dir) / "rip_policy.h").is_file():
            raise BuildError(f"policy_dir = {policy_dir}: no rip_policy.h there (export one with rip-export)")
        command.append(f"POLICY_DIR={Path(policy_dir).resolve()}")
    if config:
        command.append(f"CONFIG={' '.join(config)}")
    for name, sign in zip(("ARM_ENCODER_SIGN", "PENDULUM_ENCODER_SIGN"), encoder_signs, strict=True):
        if sign != 1:
            command.append(f"{name}={sign}")
    return [*command, *goals]


def image_path(target: str, precision: str = "f32", suffix: str = ".elf") -> Path:
    if target not in TARGETS:
        raise BuildError(f"target = {target!r}: expected one of {', '.join(TARGETS)}")
    return FIRMWARE_BUILD_DIR / f"{target}-{precision}" / f"firmware{suffix}"


def run_make(goals: Sequence[str], precision: str = "f32", policy_dir: Path | None = None,
             config: Sequence[str] = (), encoder_signs: tuple[int, int] = (1, 1)) -> str:  # fmt: skip
    """Run make and return its output; BuildError with the output if it fails."""
    if shutil.which("arm-none-eabi-gcc") is None:
        raise BuildError("arm-none-eabi-gcc not found: install the toolchain with `make toolchain`")
    command = make_command(goals, precision, policy_dir, config, encoder_signs)
    # Two processes building at once (two rip-hil, the test workers) would write the same objects and
    # images: they take turns, and the second finds the images up to date.
    FIRMWARE_BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(FIRMWARE_BUILD_DIR / ".make.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        result = subprocess.run(command, capture_output=True, text=True)
    output = result.stdout + result.stderr
    if result.returncode != 0:
        raise BuildError(f"{' '.join(command)} failed ({result.returncode}):\n{output}")
    return output


def build_image(target: str, precision: str = "f32", policy_dir: Path | None = None,
                config: Sequence[str] = ()) -> Path:  # fmt: skip
    """Build one firmware image and return its ELF."""
    run_make([target], precision, policy_dir, config)
    return image_path(target, precision)


def shipped_policy_dir_of(config: Sequence[str]) -> Path | None:
    """The shipped reference of the plant `config` builds for when that plant has one of its own
    (`rip-hil plant=qube_servo2` flies export/reference_qube_servo2/), else None: the Makefile's default."""
    if not any(override.startswith("plant=") for override in config):
        return None
    plant = firmware_config(config).plant.name
    directory = reference_policy_dir(plant)
    if plant == "seed_rip" or not (directory / "rip_policy.h").is_file():
        return None
    return directory


def default_policy_dir(config: Sequence[str] = ()) -> Path:
    """Where a build for `config` without POLICY_DIR takes the policy from: the plant's own shipped reference
    (`shipped_policy_dir_of`), else export/reference when it is there, else the random-actor export in the
    build directory (what firmware/Makefile does)."""
    own = shipped_policy_dir_of(config)
    if own is not None:
        return own
    if (REFERENCE_POLICY_DIR / "rip_policy.h").is_file():
        return REFERENCE_POLICY_DIR
    return FIRMWARE_BUILD_DIR / "random_policy"
