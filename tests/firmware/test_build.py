"""Firmware builds: both targets and both precisions link within the flash and RAM budget (the build prints
the numbers and fails above it); the constants header carries the plant file's values."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from rip_torchrl.config import ConfigError
from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.hil.build import image_path, make_command
from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from rip_torchrl.interface.manifest import header_defines
from rip_torchrl.plant.params import load_plant
from rip_torchrl.resources import FIRMWARE_DIR, REFERENCE_POLICY_DIR

SIZE_LINE = re.compile(r"build/(\S+)-(f32|q8)/firmware\.elf: flash (\d+) B \(budget (\d+)\), RAM (\d+) B")
FLASH_BUDGET, RAM_BUDGET = 32 * 1024, 8 * 1024


def test_images_fit_the_budget(firmware_builds):
    sizes = {}
    for precision in ("f32", "q8"):
        for target in ("qemu", "stm32f4"):
            elf = image_path(target, precision)
            result = subprocess.run([str(FIRMWARE_DIR / "tools" / "size_budget.sh"), str(elf), str(FLASH_BUDGET),
                                     str(RAM_BUDGET)], capture_output=True, text=True, cwd=FIRMWARE_DIR)  # fmt: skip
            print(result.stdout.strip())
            match = SIZE_LINE.search(result.stdout.replace(str(FIRMWARE_DIR) + "/", ""))
            assert match, result.stdout + result.stderr
            sizes[target, precision] = int(match[3]), int(match[5])
            assert result.returncode == 0
    for (target, precision), (flash, ram) in sizes.items():
        assert flash <= FLASH_BUDGET and ram <= RAM_BUDGET, f"{target} {precision}: {flash} B flash, {ram} B RAM"
    # The float policy carries four times the weight bytes of the int8 one.
    assert sizes["stm32f4", "q8"][0] < sizes["stm32f4", "f32"][0]


def test_budget_check_fails_above_the_budget(firmware_builds):
    elf = image_path("stm32f4", "f32")
    result = subprocess.run([str(FIRMWARE_DIR / "tools" / "size_budget.sh"), str(elf), "4096", str(RAM_BUDGET)],
                            capture_output=True, text=True)  # fmt: skip
    assert result.returncode != 0 and "size budget exceeded" in result.stderr


@pytest.mark.parametrize("plant_name", ["seed_rip", "qube_servo2"])
def test_constants_header_comes_from_the_plant_file(plant_name):
    constants = FirmwareConstants.from_config(firmware_config([f"plant={plant_name}"]))
    defines = header_defines(constants.header())
    plant = load_plant(plant_name)
    assert float(defines["RIP_MAX_VOLTAGE_V"].rstrip("f")) == np.float32(plant.motor.max_voltage)
    assert float(defines["RIP_ARM_LIMIT_RAD"].rstrip("f")) == np.float32(plant.arm.limit)
    assert defines["RIP_COUNTS_PER_REVOLUTION"] == "2048u" and defines["RIP_PERIOD_US"] == "5000u"
    a = np.exp(-2 * np.pi * 50.0 * 0.005)
    assert float(defines["RIP_VELOCITY_FILTER_A"].rstrip("f")) == np.float32(a)
    assert float(defines["RIP_VELOCITY_FILTER_B"].rstrip("f")) == np.float32(1 - a)
    assert float(defines["RIP_RESOLUTION_RAD"].rstrip("f")) == np.float32(2 * np.pi / 2048)


def test_constants_follow_the_env_config_and_name_bad_values():
    default = FirmwareConstants.from_config(firmware_config())
    finer = FirmwareConstants.from_config(firmware_config(["env.sensors.counts_per_revolution=4096"]))
    assert finer.counts_per_revolution == 4096 and finer.config_id != default.config_id
    with pytest.raises(ConfigError, match=r"env\.sensors\.counts_per_revolution = 0"):
        FirmwareConstants.from_config(firmware_config(["env.sensors.counts_per_revolution=0"]))
    with pytest.raises(ConfigError, match=r"env\.period"):
        FirmwareConstants.from_config(firmware_config(["env.period=0.0000005", "env.episode_time=0.000001"]))


def test_the_firmware_default_config_flies_the_nominal_plant_in_lock_step_with_the_realistic_sensors():
    env = make_base_env(firmware_config())
    assert not env.randomization.enabled and not env.has_latency and env.action_delay == 0
    assert env.sensors.counts_per_revolution == 2048 and not env.sensors.ideal and not env.sensors.draws_count_phase


def copy_of_the_reference_policy(directory):
    shutil.copytree(REFERENCE_POLICY_DIR, directory, ignore=shutil.ignore_patterns("training_run", "eval"))
    return directory


def build_policy_object(policy_dir, build_dir, config=()):
    """Only the policy's object file, in a build directory of its own (the shared one stays as it is)."""
    goal = str(build_dir / "qemu-f32" / "rip_policy.o")
    command = [*make_command([goal], "f32", policy_dir, config), f"BUILD={build_dir}"]
    return subprocess.run(command, capture_output=True, text=True)


@pytest.mark.skipif(not (REFERENCE_POLICY_DIR / "manifest.json").is_file(), reason="export/reference not shipped")
def test_a_policy_set_as_exported_builds(tmp_path):
    result = build_policy_object(copy_of_the_reference_policy(tmp_path / "policy"), tmp_path / "build")
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.skipif(not (REFERENCE_POLICY_DIR / "manifest.json").is_file(), reason="export/reference not shipped")
def test_another_policy_copied_in_with_older_file_times_rebuilds_the_policy_object(tmp_path):
    # `cp -a`, `rsync -a` or an unpacked archive keep the files' old times: make's timestamps alone once
    # linked the previous policy into rip-hil's firmware without a word
    policy, build = copy_of_the_reference_policy(tmp_path / "policy"), tmp_path / "build"
    assert build_policy_object(policy, build).returncode == 0
    built = (build / "qemu-f32" / "rip_policy.o").read_bytes()
    other = tmp_path / "other"
    subprocess.run([sys.executable, "-m", "rip_torchrl.hil.policy_sources", "--out", str(other)], check=True)
    an_hour_ago = time.time() - 3600
    for name in ("rip_policy.h", "rip_policy_f32.c", "manifest.json"):
        shutil.copyfile(other / name, policy / name)
        os.utime(policy / name, (an_hour_ago, an_hour_ago))
    result = build_policy_object(policy, build)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (build / "qemu-f32" / "rip_policy.o").read_bytes() != built, "the object of the policy copied in"


@pytest.mark.skipif(not (REFERENCE_POLICY_DIR / "manifest.json").is_file(), reason="export/reference not shipped")
def test_a_policy_file_that_differs_from_its_manifest_fails_the_build_naming_it(tmp_path):
    policy = copy_of_the_reference_policy(tmp_path / "policy")
    source = policy / "rip_policy_f32.c"
    source.write_text(source.read_text() + "/* edited after the export */\n")
    result = build_policy_object(policy, tmp_path / "build")
    assert result.returncode != 0
    assert f"policy check: {source}: sha256 " in result.stderr
    assert "differs from manifest.json's" in result.stderr and "export it again with rip-export" in result.stderr
    assert not (tmp_path / "build" / "qemu-f32" / "rip_policy.o").exists()


@pytest.mark.skipif(not (REFERENCE_POLICY_DIR / "manifest.json").is_file(), reason="export/reference not shipped")
def test_a_policy_exported_for_another_motor_voltage_fails_the_build_naming_both(tmp_path):
    # The firmware turns an action into volts with its constants' RIP_MAX_VOLTAGE_V: seed_rip's policy (24 V a
    # unit action) built with the QUBE's constants (12 V) would drive the motor at half the voltages it learned
    policy = copy_of_the_reference_policy(tmp_path / "policy")
    result = build_policy_object(policy, tmp_path / "build", ["plant=qube_servo2"])
    assert result.returncode != 0
    assert (f"policy check: {policy / 'manifest.json'}: exported for plant seed_rip (period 0.005 s, 24 V per unit "
            "action), the firmware's constants are for plant qube_servo2 (period 0.005 s, 12 V): export the policy "
            "for this plant, or build with its POLICY_DIR") in result.stderr  # fmt: skip
    assert not (tmp_path / "build" / "qemu-f32" / "rip_policy.o").exists()
