"""What the controller measures: encoder angles and velocity estimates.

Ideal sensors (the default) report the true angles and velocities. Otherwise
angles are quantized like an incremental encoder (count = floor(angle /
resolution + count_phase)), optional Gaussian noise is added, and velocities are estimated
the way firmware does: a finite difference of successive measured angles over
the control period, through a first-order low-pass filter

    v_k = a v_{k-1} + (1 - a) (angle_k - angle_{k-1}) / Ts,   a = exp(-2 pi f_c Ts).

The filter starts at rest at every reset (the firmware knows no better).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class SensorModel:
    """counts_per_revolution: encoder counts per revolution (0 = no quantization);
    angle_noise_std: Gaussian noise on each angle (rad); velocity_cutoff_hz: the
    estimator's low-pass cutoff (Hz); count_phase: where the count edges sit, in counts
    past each multiple of the resolution, in [0, 1) (0: floor, 0.5: the nearest count).
    A rig zeroes its encoders wherever they rest at power-up, so on a real one the
    phase is anywhere in the count, and a balance that centres the reading parks the
    arm by an amount that follows it (BENCHMARKS.md); random_count_phase: each episode
    draws each encoder's phase from U[0, 1) instead of count_phase, as a rig powered up
    anew (the env draws it at reset, `RotaryPendulumEnv.count_phase_per_episode`)."""

    counts_per_revolution: int = 0
    angle_noise_std: float = 0.0
    velocity_cutoff_hz: float = 50.0
    count_phase: float = 0.0
    random_count_phase: bool = False

    def __post_init__(self) -> None:
        if self.counts_per_revolution < 0:
            raise ValueError(f"sensors.counts_per_revolution = {self.counts_per_revolution}: must be >= 0")
        if not (math.isfinite(self.angle_noise_std) and self.angle_noise_std >= 0):
            raise ValueError(f"sensors.angle_noise_std = {self.angle_noise_std}: must be finite and >= 0")
        if not (math.isfinite(self.velocity_cutoff_hz) and self.velocity_cutoff_hz > 0):
            raise ValueError(f"sensors.velocity_cutoff_hz = {self.velocity_cutoff_hz}: must be finite and > 0")
        if not 0.0 <= self.count_phase < 1.0:  # also refuses NaN
            raise ValueError(f"sensors.count_phase = {self.count_phase}: must be in [0, 1) count")

    @property
    def ideal(self) -> bool:
        return self.counts_per_revolution == 0 and self.angle_noise_std == 0.0

    @property
    def resolution(self) -> float:
        """One encoder count (rad)."""
        return 2.0 * math.pi / self.counts_per_revolution

    def measure_angles(self, angles: Tensor, generator: torch.Generator, count_phase: Tensor | None = None) -> Tensor:
        """Measured [theta, phi] from true angles [..., 2] (rad); `count_phase` (broadcast to `angles`, in counts)
        replaces the fixed `count_phase`, e.g. an episode's drawn phases."""
        if self.angle_noise_std > 0:
            noise = torch.randn(angles.shape, generator=generator, dtype=angles.dtype)
            angles = angles + self.angle_noise_std * noise
        if self.counts_per_revolution:
            phase = self.count_phase if count_phase is None else count_phase
            angles = torch.floor(angles / self.resolution + phase) * self.resolution
        return angles

    @property
    def draws_count_phase(self) -> bool:
        """Whether each episode draws its encoders' count phases (only quantized angles have one)."""
        return self.random_count_phase and self.counts_per_revolution > 0

    @staticmethod
    def draw_count_phases(rows: int, generator: torch.Generator, dtype: torch.dtype) -> Tensor:
        """Each encoder's count phase [rows, 2] (arm, pendulum) for `rows` new episodes, U[0, 1)."""
        return torch.rand(rows, 2, generator=generator, dtype=dtype)

    def filter_coefficient(self, period: float) -> float:
        """The low-pass pole a of the velocity estimator for control period `period` (s)."""
        return math.exp(-2.0 * math.pi * self.velocity_cutoff_hz * period)

    def estimate_velocities(
        self, angles: Tensor, previous_angles: Tensor, previous_velocities: Tensor, period: float
    ) -> Tensor:
        """Filtered finite-difference velocities [..., 2] (rad/s)."""
        a = self.filter_coefficient(period)
        return a * previous_velocities + (1.0 - a) * (angles - previous_angles) / period
