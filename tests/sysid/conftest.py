"""Recordings of simulated excitation runs with known plants: what `rip-monitor --excite --record` writes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from rip_torchrl.evaluation.recording import Recording
from rip_torchrl.plant.dynamics import coefficients
from rip_torchrl.plant.params import PlantParams, load_plant
from rip_torchrl.plant.simulator import Simulator

COUNTS = 2048
PERIOD = 0.005


def simulate_recording(plant: PlantParams, seconds: float, amplitude: float = 3.0, seed: int = 0,
                       centring: tuple[float, float] = (10.0, 0.5)) -> Recording:  # fmt: skip
    """A PRBS (5 steps per bit) with the firmware's arm centring, from hanging at rest, through 2048-count
    encoders (floor), as one run of a recording."""
    steps = round(seconds / PERIOD)
    simulator = Simulator(plant, period=PERIOD)
    k = coefficients(plant, dtype=torch.float64)
    levels = np.random.default_rng(seed).choice([-1.0, 1.0], size=steps // 5 + 1).repeat(5)[:steps] * amplitude
    resolution = 2 * math.pi / COUNTS
    state = torch.tensor([0.0, math.pi, 0.0, 0.0, 0.0], dtype=torch.float64)
    arm, pendulum, voltage = [], [], []
    velocity, smoothing = 0.0, math.exp(-2 * math.pi * 50.0 * PERIOD)
    for step in range(steps):
        arm.append(math.floor(float(state[0]) / resolution))
        pendulum.append(math.floor(float(state[1]) / resolution))
        if step:
            velocity = smoothing * velocity + (1 - smoothing) * (arm[-1] - arm[-2]) * resolution / PERIOD
        volts = levels[step] - centring[0] * arm[-1] * resolution - centring[1] * velocity
        volts = max(-0.5 * plant.motor.max_voltage, min(0.5 * plant.motor.max_voltage, volts))
        voltage.append(volts)
        state = simulator.step(state, torch.tensor(volts, dtype=torch.float64), k)
    arrays = {
        "step": np.arange(steps, dtype=np.int64)[None],
        "arm_count": np.array(arm, dtype=np.int32)[None],
        "pendulum_count": np.array(pendulum, dtype=np.int32)[None],
        "voltage": np.array(voltage, dtype=np.float32)[None],
        **{key: np.zeros((1, steps), dtype=np.int64) for key in ("step_us", "state", "faults")},
    }
    return Recording(PERIOD, COUNTS, 0, 0, "tests/sysid", np.array([steps]), arrays)


@pytest.fixture(scope="session")
def prior() -> PlantParams:
    return load_plant("seed_rip")


@pytest.fixture(scope="session")
def hidden(prior: PlantParams) -> PlantParams:
    """seed_rip with what a user cannot measure off by 8-25 % (k_t = k_e kept)."""
    return prior.replace(**{"arm.inertia": prior.arm.inertia * 1.12, "arm.damping": prior.arm.damping * 0.8,
                            "pendulum.inertia": prior.pendulum.inertia * 0.75,
                            "pendulum.damping": prior.pendulum.damping * 1.25,
                            "motor.inductance": prior.motor.inductance * 0.92,
                            "motor.torque_constant": prior.motor.torque_constant * 1.1,
                            "motor.back_emf_constant": prior.motor.back_emf_constant * 1.1})  # fmt: skip


@pytest.fixture(scope="session")
def excitation_file(hidden: PlantParams, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("recordings") / "excitation.npz"
    simulate_recording(hidden, seconds=6.0).save(path)
    return path
