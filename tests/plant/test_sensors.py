"""The encoder model: where its count edges sit, and what a bad phase is told."""

import math

import pytest
import torch

from rip_torchrl.plant.sensors import SensorModel

COUNT = 2 * math.pi / 2048


def _read(phase: float, counts: list[float]) -> list[float]:
    sensors = SensorModel(counts_per_revolution=2048, count_phase=phase)
    angles = torch.tensor([[value * COUNT, 0.0] for value in counts], dtype=torch.float64)
    return (sensors.measure_angles(angles, torch.Generator()) / COUNT)[:, 0].round().tolist()


def test_an_encoder_reads_the_count_below_the_angle_by_default():
    assert _read(0.0, [0.0, 0.4, 0.6, 0.99, -0.01, -0.6]) == [0, 0, 0, 0, -1, -1]


def test_a_count_grid_shifted_by_half_a_count_reads_the_nearest_count():
    """A rig's power-up zeroes its encoder wherever the pendulum rests, so at the top the edges may sit anywhere
    within a count: count_phase is that place, and 0.5 reads the nearest count."""
    assert _read(0.5, [0.0, 0.4, 0.6, 0.99, -0.01, -0.6]) == [0, 0, 1, 1, 0, -1]


@pytest.mark.parametrize("phase", [-0.1, 1.0, math.nan])
def test_a_count_phase_outside_one_count_is_refused(phase):
    with pytest.raises(ValueError, match=rf"^sensors.count_phase = {phase}: must be in \[0, 1\) count$"):
        SensorModel(counts_per_revolution=2048, count_phase=phase)
