"""A firmware image booted in QEMU, and the env (plant and sensors) the firmware is built for."""

from __future__ import annotations

import pytest
import torch

from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.hil.build import build_image
from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from rip_torchrl.hil.qemu import QemuFirmware


@pytest.fixture(scope="session")
def hil_config():
    return firmware_config()


@pytest.fixture(scope="session")
def qemu_image(hil_config):
    return build_image("qemu", "f32")


@pytest.fixture(scope="module")
def firmware(qemu_image):
    with QemuFirmware(qemu_image) as running:
        yield running


@pytest.fixture
def plant_env(hil_config):
    torch.set_num_threads(1)
    return make_base_env(hil_config, seed=0)


@pytest.fixture(scope="session")
def constants(hil_config) -> FirmwareConstants:
    return FirmwareConstants.from_config(hil_config)
