"""Firmware builds: both targets and both precisions link within the flash and RAM budget (the build prints
the numbers and fails above it); the constants header carries the plant file's values."""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest

from rip_torchrl.config import ConfigError
from rip_torchrl.hil.build import FIRMWARE_DIR, image_path
from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from rip_torchrl.plant.params import load_plant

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


def _defines(header: str) -> dict[str, str]:
    return dict(re.findall(r"#define (\w+) (\S+)", header))


@pytest.mark.parametrize("plant_name", ["seed_rip", "qube_servo2"])
def test_constants_header_comes_from_the_plant_file(plant_name):
    constants = FirmwareConstants.from_config(firmware_config([f"plant={plant_name}"]))
    defines = _defines(constants.header())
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
