"""The firmware's observation (encoder counts -> angles -> filtered finite-difference velocities -> eq. 16)
is the one the training env computes with `env=sim2real` sensors, checked on a fast env episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_base_env, make_env
from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from tests.firmware.conftest import run_harness

STEPS = 1000
SENSOR_CHAIN = 1


@pytest.fixture(scope="module")
def env_rollout():
    """One env episode under a 1 Hz full-swing voltage (arm and pendulum up to ~10 and ~17 rad/s; the arm's
    travel limit is lifted so the episode runs to the end), and the encoder counts its sensor model measured."""
    env = make_env(firmware_config(["plant.arm.limit=1000.0"]), seed=3)
    time = torch.arange(STEPS) * env.base_env.period

    def policy(tensordict):
        step = int(tensordict["step_count"])
        tensordict["action"] = (0.8 * torch.sin(2 * torch.pi * 1.0 * time[step])).reshape(1)
        return tensordict

    with torch.no_grad():
        rollout = env.rollout(STEPS, policy, break_when_any_done=False)
    assert not rollout["next", "done"][:-1].any(), "the episode must run to the end without a reset"
    resolution = env.base_env.sensors.resolution
    angles = torch.cat((rollout["arm_angle"], rollout["pendulum_angle"]), dim=-1)
    counts = torch.round(angles / resolution).to(torch.int32).numpy()
    return counts, rollout["observation"].numpy()


@pytest.mark.parametrize("target", ["host", "qemu"])
def test_firmware_observation_matches_the_env(firmware_builds, env_rollout, target, tmp_path):
    counts, env_observation = env_rollout
    output = run_harness(target, "f32", SENSOR_CHAIN, counts.astype("<i4"), tmp_path)
    firmware = np.frombuffer(output, dtype="<f4").reshape(len(counts), 7)
    angle_error = np.abs(firmware[:, [0, 1, 3, 4]] - env_observation[:, [0, 1, 3, 4]]).max()
    velocity_error = np.abs(firmware[:, [2, 5]] - env_observation[:, [2, 5]]).max()
    velocity_scale = np.abs(env_observation[:, [2, 5]]).max()
    print(f"{target}: {len(counts)} steps, max |sin/cos error| {angle_error:.3g}, "
          f"max |velocity error| {velocity_error:.3g} rad/s of {velocity_scale:.3g} rad/s")  # fmt: skip
    assert velocity_scale > 10.0, "the trajectory should move fast"
    assert angle_error <= 2e-6, f"sin/cos of the encoder angles differ by {angle_error}"
    assert velocity_error <= 1e-5 * velocity_scale, f"velocity estimates differ by {velocity_error} rad/s"


def test_rip_train_measures_with_the_firmware_constants():
    """Train as deployed: rip-train's default env reads the encoders and velocity filter the firmware is
    generated from (one config, one header), not a second copy. Where the count edges sit is not among them:
    that is where a rig's encoders were zeroed at power-up, which training draws per episode."""
    training = compose_config()
    firmware = FirmwareConstants.from_config(firmware_config())
    sensors = make_base_env(training).sensors
    assert sensors.draws_count_phase and not firmware.sensors.draws_count_phase
    assert dataclasses.replace(sensors, random_count_phase=False) == firmware.sensors
    assert FirmwareConstants.from_config(training).config_id == firmware.config_id
