"""The seed's Table III metrics and the steady-state balance quality, per episode, on batched trajectories
(docs/evaluation.md defines each).

Trajectories are time-major per episode: `states` [N, T+1, 5] at t = k Ts for
k = 0..T (k = 0 is the reset state), `voltages` [N, T] the voltage applied
from t = k Ts to (k+1) Ts, `valid` [N, T+1] true for the states that belong
to the episode (an episode that leaves the arm's hardware travel ends there).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from rip_torchrl.task.reward import wrap_angle
from rip_torchrl.task.success import UPRIGHT_THRESHOLD, balanced_from, swing_up_success

ARM_TRAVEL = math.pi / 3  # rad: the paper keeps the arm inside +-pi/3
HOLD_TIME = 1.0  # s: Table III's swing-up time asks |phi| < 0.2 rad for at least this long
PENDULUM_STEP = math.pi  # rad: the swing-up step of the pendulum, hanging (pi) to upright (0)
STEADY_STATE_TIME = 2.0  # s: the steady-state metrics look at the last this long of each episode
OSCILLATION_STD = 1e-6  # V: below this voltage std in the window nothing oscillates (no limit-cycle frequency)

# metric name -> unit; for every one of them larger is worse except `limit_cycle_frequency`, whose
# aggregated "worst" is just its largest value
METRICS: dict[str, str] = {
    "swing_up_time": "s",
    "arm_rmse": "rad",
    "pendulum_rmse": "rad",
    "arm_overshoot": "%",
    "pendulum_overshoot": "%",
    "max_abs_arm_angle": "rad",
    "rms_voltage": "V",
    "chattering": "V",
    "steady_pendulum_rmse": "rad",
    "steady_arm_rmse": "rad",
    "steady_arm_offset": "rad",
    "steady_voltage_std": "V",
    "limit_cycle_amplitude": "V",
    "limit_cycle_frequency": "Hz",
}
STEADY_STATE_METRICS = tuple(name for name in METRICS if name.startswith(("steady_", "limit_cycle_")))


def swing_up_index(
    pendulum_angle: Tensor, hold_steps: int, valid: Tensor | None = None, threshold: float = UPRIGHT_THRESHOLD
) -> Tensor:
    """First step index k from which |wrap(phi)| < threshold holds for `hold_steps` states
    (k .. k + hold_steps - 1), per episode ([N, T+1] -> [N], int64); -1 where it never does."""
    upright = wrap_angle(pendulum_angle).abs() < threshold
    if valid is not None:
        upright = upright & valid
    count = upright.shape[-1]
    if hold_steps > count:
        return torch.full(upright.shape[:-1], -1, dtype=torch.int64)
    running = torch.nn.functional.pad(torch.cumsum(upright.int(), dim=-1), (1, 0))
    window = running[..., hold_steps:] - running[..., : count - hold_steps + 1]
    held = window == hold_steps
    first = held.int().argmax(dim=-1)
    return torch.where(held.any(dim=-1), first, torch.full_like(first, -1))


def valid_from_done(done: Tensor) -> Tensor:
    """`valid` [N, T+1] from the per-step done flags [N, T] of one episode per row: state k+1 belongs
    to the episode while no step before k ended it (later steps are TorchRL's auto-reset rows)."""
    ended_before = torch.cumsum(done.int(), dim=-1) - done.int() > 0
    return torch.cat((torch.ones_like(done[..., :1]), ~ended_before), dim=-1)


def episode_metrics(
    states: Tensor,
    voltages: Tensor,
    period: float,
    valid: Tensor | None = None,
    terminated: Tensor | None = None,
    arm_travel: float = ARM_TRAVEL,
    hold_time: float = HOLD_TIME,
    steady_state_time: float = STEADY_STATE_TIME,
) -> dict[str, Tensor]:
    """Table III, effort and steady-state metrics per episode, each a float64 tensor [N] (booleans for
    `success`, `swung_up`, `left_arm_travel`). Metrics after swing-up are NaN where the pendulum never
    swung up; steady-state metrics (`steady_state_metrics`, over the last `steady_state_time` s) are NaN
    where the episode did not run to the end.

    states [N, T+1, 5], voltages [N, T] (V), period Ts (s), valid [N, T+1] (default: all valid),
    terminated [N]: the episode ended on leaving the arm's hardware travel (default: it ended before T).
    """
    states = states.to(torch.float64)
    voltages = voltages.to(torch.float64)
    if valid is None:
        valid = torch.ones(states.shape[:-1], dtype=torch.bool)
    steps = states.shape[-2]
    arm_angle = states[..., 0]
    pendulum_angle = wrap_angle(states[..., 1])
    start = swing_up_index(pendulum_angle, round(hold_time / period), valid)
    swung_up = start >= 0
    index = torch.arange(steps)
    after = valid & swung_up.unsqueeze(-1) & (index >= start.unsqueeze(-1))
    samples = after.sum(-1).clamp(min=1)
    nan = torch.full_like(start, math.nan, dtype=torch.float64)

    def rms_after(angle: Tensor) -> Tensor:
        return torch.where(swung_up, torch.sqrt((angle.square() * after).sum(-1) / samples), nan)

    # The pendulum overshoots when it swings past upright, away from the side it arrived from.
    arrival_side = torch.sign(pendulum_angle.gather(-1, start.clamp(min=0).unsqueeze(-1)))
    past_upright = torch.where(after, -arrival_side * pendulum_angle, 0.0).amax(-1).clamp(min=0.0)
    arm_excursion = torch.where(after, arm_angle.abs(), 0.0).amax(-1)

    max_abs_arm = torch.where(valid, arm_angle.abs(), 0.0).amax(-1)
    if terminated is None:
        terminated = ~valid[..., -1]
    # Success as in `task.success`, and balanced without a break from the swing-up on.
    held_from_swing_up = balanced_from(states) <= start
    success = swung_up & held_from_swing_up & ~terminated & swing_up_success(states, arm_limit=arm_travel)

    voltage_valid = valid[..., 1:]
    applied = voltages.where(voltage_valid, 0.0)
    voltage_count = voltage_valid.sum(-1).clamp(min=1)
    change_valid = voltage_valid[..., 1:]
    change = (applied[..., 1:] - applied[..., :-1]).abs().where(change_valid, 0.0)
    return {
        "success": success,
        "swung_up": swung_up,
        "terminated": terminated,
        "left_arm_travel": max_abs_arm > arm_travel,
        "swing_up_time": torch.where(swung_up, start.to(torch.float64) * period, nan),
        "arm_rmse": rms_after(arm_angle),
        "pendulum_rmse": rms_after(pendulum_angle),
        "arm_overshoot": torch.where(swung_up, 100.0 * arm_excursion / arm_travel, nan),
        "pendulum_overshoot": torch.where(swung_up, 100.0 * past_upright / PENDULUM_STEP, nan),
        "max_abs_arm_angle": max_abs_arm,
        "rms_voltage": torch.sqrt(applied.square().sum(-1) / voltage_count),
        "chattering": change.sum(-1) / change_valid.sum(-1).clamp(min=1),
        **steady_state_metrics(states, voltages, period, valid & ~terminated.unsqueeze(-1), steady_state_time),
    }


def steady_state_metrics(
    states: Tensor, voltages: Tensor, period: float, valid: Tensor, window_time: float = STEADY_STATE_TIME
) -> dict[str, Tensor]:
    """Balance quality over the last W = round(window_time / period) states and voltages of each episode,
    float64 tensors [N]; NaN for an episode not valid to its end (any of its last W states invalid) or
    shorter than W steps. `limit_cycle_frequency` (Hz) is the largest non-DC bin of the plain (unwindowed)
    rfft of the mean-removed window voltage, resolution 1 / (W Ts); NaN also when the voltage std < 1e-6 V.

    states [N, T+1, 5], voltages [N, T] (V), period Ts (s), valid [N, T+1].
    """
    states = states.to(torch.float64)
    voltages = voltages.to(torch.float64)
    window = round(window_time / period)
    if window < 2 or voltages.shape[-1] < window:  # too short an episode (or window) for any figure
        nan = torch.full(states.shape[:-2], math.nan, dtype=torch.float64)
        return {name: nan.clone() for name in STEADY_STATE_METRICS}
    defined = valid[..., -window:].all(-1)
    arm_angle = states[..., -window:, 0]
    pendulum_angle = wrap_angle(states[..., -window:, 1])
    applied = voltages[..., -window:]
    voltage_std = applied.std(-1, correction=0)
    spectrum = torch.fft.rfft(applied - applied.mean(-1, keepdim=True), dim=-1).abs()
    frequency = (spectrum[..., 1:].argmax(-1) + 1).to(torch.float64) / (window * period)
    nan = torch.full_like(voltage_std, math.nan)
    return {
        "steady_pendulum_rmse": torch.where(defined, pendulum_angle.square().mean(-1).sqrt(), nan),
        "steady_arm_rmse": torch.where(defined, arm_angle.square().mean(-1).sqrt(), nan),
        "steady_arm_offset": torch.where(defined, arm_angle.mean(-1).abs(), nan),
        "steady_voltage_std": torch.where(defined, voltage_std, nan),
        "limit_cycle_amplitude": torch.where(defined, math.sqrt(2.0) * voltage_std, nan),
        "limit_cycle_frequency": torch.where(defined & (voltage_std >= OSCILLATION_STD), frequency, nan),
    }


def aggregate(per_episode: dict[str, Tensor]) -> dict[str, dict[str, float]]:
    """Median and worst (largest; for `limit_cycle_frequency` just the largest) of each metric of `METRICS`
    over the episodes where it is defined, with the count of those episodes; rates for the boolean flags."""
    summary: dict[str, dict[str, float]] = {}
    for name in ("success", "swung_up", "terminated", "left_arm_travel"):
        summary[name] = {"rate": per_episode[name].double().mean().item()}
    for name in METRICS:
        values = per_episode[name]
        defined = values[~torch.isnan(values)]
        summary[name] = {
            "median": defined.quantile(0.5).item() if defined.numel() else math.nan,
            "worst": defined.max().item() if defined.numel() else math.nan,
            "episodes": int(defined.numel()),
        }
    return summary
