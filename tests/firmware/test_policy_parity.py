"""The policy as the firmware runs it agrees with the exported model: the float build with `actor.onnx`
(onnxruntime) within 1e-5, the int8 build bit for bit with the integer reference (`actor_int8.json`),
on the host and on the Cortex-M4 under QEMU."""

from __future__ import annotations

import numpy as np
import pytest

from rip_torchrl.export.runtime import Int8Actor, OnnxActor
from tests.firmware.conftest import run_harness

POLICY = 2
COUNT = 4000


@pytest.fixture(scope="module")
def observations() -> np.ndarray:
    """Eq. 16 observations over the range the plant visits (angles anywhere, velocities up to 30 rad/s)."""
    rng = np.random.default_rng(5)
    arm, pendulum = rng.uniform(-np.pi, np.pi, (2, COUNT))
    arm_velocity, pendulum_velocity = rng.uniform(-30.0, 30.0, (2, COUNT))
    previous_action = rng.uniform(-1.0, 1.0, COUNT)
    columns = (np.sin(arm), np.cos(arm), arm_velocity, np.sin(pendulum), np.cos(pendulum), pendulum_velocity,
               previous_action)  # fmt: skip
    return np.stack(columns, axis=1).astype(np.float32)


@pytest.mark.parametrize("target", ["host", "qemu"])
def test_float_build_matches_onnx(firmware_builds, policy_dir, observations, target, tmp_path):
    output = run_harness(target, "f32", POLICY, observations, tmp_path)
    firmware = np.frombuffer(output, dtype="<f4")
    onnx = OnnxActor(policy_dir / "actor.onnx")(observations)[:, 0]
    error = np.abs(firmware - onnx).max()
    print(f"{target} f32 ({policy_dir.name}): max |firmware - onnx| = {error:.3g} over {COUNT} observations, "
          f"action range [{onnx.min():.3f}, {onnx.max():.3f}]")  # fmt: skip
    assert onnx.std() > 1e-3, "the policy should not be constant on these observations"
    assert error <= 1e-5


@pytest.mark.parametrize("target", ["host", "qemu"])
def test_int8_build_is_bit_exact_with_the_integer_reference(firmware_builds, policy_dir, observations, target,
                                                            tmp_path):  # fmt: skip
    output = run_harness(target, "q8", POLICY, observations, tmp_path)
    firmware = np.frombuffer(output, dtype="<f4")
    reference = Int8Actor(policy_dir)(observations)[:, 0].astype(np.float32)
    mismatches = int(np.count_nonzero(firmware.view(np.uint32) != reference.view(np.uint32)))
    print(f"{target} q8 ({policy_dir.name}): {mismatches} of {COUNT} actions differ from the int8 reference")
    assert mismatches == 0
