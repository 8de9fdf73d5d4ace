"""The Table III comparison: a printed table with the paper's row beside ours, and `metrics.json`."""

from __future__ import annotations

import math
from typing import Any

from torch import Tensor

from rip_torchrl.evaluation.metrics import METRICS, aggregate

# Table III of the seed paper (TD3, simulation).
PAPER: dict[str, float] = {
    "swing_up_time": 2.24,
    "arm_rmse": 0.1823,
    "pendulum_rmse": 9e-4,
    "arm_overshoot": 27.56,
    "pendulum_overshoot": 0.50,
}
LABELS: dict[str, str] = {
    "swing_up_time": "swing-up time",
    "arm_rmse": "arm RMSE after swing-up",
    "pendulum_rmse": "pendulum RMSE after swing-up",
    "arm_overshoot": "arm overshoot",
    "pendulum_overshoot": "pendulum overshoot",
    "max_abs_arm_angle": "max |theta|",
    "rms_voltage": "RMS voltage",
    "chattering": "chattering mean |dV|",
    "steady_pendulum_rmse": "steady pendulum RMSE",
    "steady_arm_rmse": "steady arm RMSE",
    "steady_arm_offset": "steady arm offset |mean|",
    "steady_voltage_std": "steady voltage std",
    "limit_cycle_amplitude": "limit-cycle amplitude",
    "limit_cycle_frequency": "limit-cycle frequency",
}
RATES: dict[str, str] = {
    "success": "success rate",
    "swung_up": "swung up (1 s held)",
    "left_arm_travel": "arm left +-pi/3",
    "terminated": "arm left hardware travel",
}


def _number(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.4g}"


def format_table(summary: dict[str, dict[str, float]], title: str) -> str:
    """Rows: Table III metrics, effort, then steady state (last 2 s); columns: paper, our median, our worst,
    episodes counted."""
    lines = [title, f"{'metric':<34}{'paper':>10}{'median':>12}{'worst':>12}{'episodes':>10}"]
    for name, label in RATES.items():
        lines.append(f"{label:<34}{'':>10}{100 * summary[name]['rate']:>11.1f}%")
    for name, unit in METRICS.items():
        row = summary[name]
        paper = _number(PAPER[name]) if name in PAPER else ""
        label = f"{LABELS[name]} ({unit})"
        lines.append(
            f"{label:<34}{paper:>10}{_number(row['median']):>12}{_number(row['worst']):>12}{row['episodes']:>10}"
        )
    return "\n".join(lines)


def metrics_payload(per_episode: dict[str, Tensor], initial_states: Tensor, header: dict[str, Any]) -> dict[str, Any]:
    """`metrics.json`: the run's header, the paper's row, aggregates and one record per episode
    (initial_states [N, 5] are the reset states)."""
    episodes = []
    for index in range(initial_states.shape[0]):
        record: dict[str, Any] = {"episode": index}
        record["initial_arm_angle"] = float(initial_states[index, 0])
        record["initial_pendulum_angle"] = float(initial_states[index, 1])
        for name, values in per_episode.items():
            value = values[index].item()
            record[name] = bool(value) if isinstance(value, bool) else float(value)
        episodes.append(record)
    return {**header, "paper": PAPER, "aggregate": aggregate(per_episode), "per_episode": episodes}
