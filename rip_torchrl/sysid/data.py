"""Recordings as fit data: per run the measured angles and the commanded voltages, cut into windows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from rip_torchrl.errors import RipError
from rip_torchrl.evaluation.recording import Recording


class SysidError(RipError, ValueError):
    """Input that cannot be identified from: a bad recording, too little data, a bad setting."""


@dataclass(frozen=True)
class Segment:
    """One run's usable stretch: angles [T, 2] (rad) measured before step t's voltage, voltages [T - 1] (V)
    applied from step t to t + 1. An angle is its count's midpoint, (count + 1/2) * resolution: encoders
    count floor(angle / resolution) (firmware/PROTOCOL.md), so the count alone is half a count low on
    average, a bias that costs a fit 15 % on the arm's damping."""

    source: str
    angles: Tensor
    voltages: Tensor

    @property
    def steps(self) -> int:
        return len(self.voltages)


@dataclass(frozen=True)
class Windows:
    """N stretches of W steps: measured angles [N, W + 1, 2] (index 0 where the window starts) and the
    voltages [N, W] between them."""

    angles: Tensor
    voltages: Tensor

    def __len__(self) -> int:
        return len(self.voltages)

    @property
    def steps(self) -> int:
        return self.voltages.shape[1]


def segments(recording: Recording, source: str) -> list[Segment]:
    """Each run of `recording` up to its length or its first latched fault (the bridge is off after one)."""
    resolution = recording.resolution
    runs = []
    for run in range(len(recording.length)):
        length = int(recording.length[run])
        faults = np.flatnonzero(recording.arrays["faults"][run, :length] != 0)
        if faults.size:
            length = int(faults[0])
        counts = np.stack([recording.arrays[key][run, :length] for key in ("arm_count", "pendulum_count")], -1)
        angles = torch.from_numpy((counts.astype(np.float64) + 0.5) * resolution)
        voltages = torch.from_numpy(recording.arrays["voltage"][run, : max(length - 1, 0)].astype(np.float64))
        if not bool(torch.isfinite(voltages).all()):
            raise SysidError(f"{source}: run {run} holds a non-finite voltage")
        if length >= 2:
            runs.append(Segment(f"{source}[{run}]", angles, voltages))
    return runs


def check_excitation(parts: Sequence[Segment], max_voltage: float, resolution: float) -> None:
    """Refuse data that cannot identify anything: no voltage, no motion, or a saturated amplifier."""
    voltages = torch.cat([part.voltages for part in parts])
    angles = torch.cat([part.angles for part in parts])
    if float(voltages.std()) < 0.01 * max_voltage:
        raise SysidError(f"no excitation: the commanded voltage varies by {float(voltages.std()):.3g} V (std); "
                         "record an excitation (rip-monitor --excite prbs --record ...)")  # fmt: skip
    motion = (angles.max(0).values - angles.min(0).values) / resolution
    if float(motion.min()) < 20:
        which = "arm" if float(motion[0]) < float(motion[1]) else "pendulum"
        raise SysidError(f"no excitation: the {which} moves over {float(motion.min()):.0f} encoder counts only; "
                         "a larger --amplitude moves it")  # fmt: skip
    saturated = float((voltages.abs() >= 0.999 * max_voltage).double().mean())
    if saturated > 0.5:
        raise SysidError(f"saturated: {saturated:.0%} of the steps command the full {max_voltage} V, where the "
                         "amplifier clips what the motor sees; a smaller --amplitude identifies it")  # fmt: skip


def split(parts: Sequence[Segment], holdout_fraction: float) -> tuple[list[Segment], list[Segment]]:
    """(fit, held-out): the last `holdout_fraction` of every run is held out for the prediction check."""
    if not 0.0 <= holdout_fraction < 1.0:
        raise SysidError(f"holdout_fraction = {holdout_fraction}: must be in [0, 1)")
    fit, held = [], []
    for part in parts:
        cut = part.steps - math.floor(part.steps * holdout_fraction)
        fit.append(Segment(part.source, part.angles[: cut + 1], part.voltages[:cut]))
        if cut < part.steps:
            held.append(Segment(part.source, part.angles[cut:], part.voltages[cut:]))
    return fit, held


def windows(parts: Sequence[Segment], steps: int) -> Windows:
    """Back-to-back windows of `steps` steps from every segment (a remainder shorter than a window is left out)."""
    angles, voltages = [], []
    for part in parts:
        for start in range(0, part.steps - steps + 1, steps):
            angles.append(part.angles[start : start + steps + 1])
            voltages.append(part.voltages[start : start + steps])
    if not voltages:
        return Windows(torch.zeros(0, steps + 1, 2, dtype=torch.float64), torch.zeros(0, steps, dtype=torch.float64))
    return Windows(torch.stack(angles), torch.stack(voltages))


def load_segments(paths: Sequence[str]) -> tuple[list[Segment], Recording]:
    """The segments of every recording in `paths`, which must share one period and encoder resolution."""
    if not paths:
        raise SysidError("recordings = []: give one or more recordings (recordings=[rec.npz])")
    parts: list[Segment] = []
    first: Recording | None = None
    for path in paths:
        recording = Recording.load(path)
        if first is None:
            first = recording
        elif (recording.period_s, recording.counts_per_revolution) != (first.period_s, first.counts_per_revolution):
            raise SysidError(f"{path}: period {recording.period_s} s and {recording.counts_per_revolution} "
                             f"counts/rev differ from {paths[0]}'s {first.period_s} s and "
                             f"{first.counts_per_revolution}")  # fmt: skip
        parts += segments(recording, str(path))
    assert first is not None
    return parts, first
