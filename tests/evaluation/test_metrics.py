"""Table III metrics on hand-made trajectories whose answers are known by construction."""

from __future__ import annotations

import math

import pytest
import torch

from rip_torchrl.evaluation.metrics import (
    METRICS,
    STEADY_STATE_METRICS,
    aggregate,
    episode_metrics,
    steady_state_metrics,
    swing_up_index,
    valid_from_done,
)
from rip_torchrl.evaluation.report import LABELS, format_table

PERIOD = 0.005  # s
STEPS = 1000  # 5 s; states at k = 0..1000
HOLD = 200  # 1 s of states


def trajectory(pendulum_angle: torch.Tensor, arm_angle: float | torch.Tensor = 0.0) -> torch.Tensor:
    """States [1, 1001, 5] with the given angles and zero velocities and current."""
    states = torch.zeros(1, STEPS + 1, 5, dtype=torch.float64)
    states[0, :, 1] = pendulum_angle
    states[0, :, 0] = arm_angle
    return states


def hanging_then_upright(upright_from: int, upright_value: float = 0.0) -> torch.Tensor:
    phi = torch.full((STEPS + 1,), math.pi, dtype=torch.float64)
    phi[upright_from:] = upright_value
    return phi


def metrics(states: torch.Tensor, voltages: torch.Tensor | None = None, **kwargs) -> dict[str, float]:
    voltages = torch.zeros(states.shape[0], STEPS, dtype=torch.float64) if voltages is None else voltages
    return {key: value[0].item() for key, value in episode_metrics(states, voltages, PERIOD, **kwargs).items()}


def test_swing_up_time_is_the_start_of_the_first_full_second_upright():
    phi = hanging_then_upright(100)
    phi[250:300] = 0.5  # 0.75 s upright, then a fall: not yet swung up
    result = metrics(trajectory(phi))
    assert result["swing_up_time"] == pytest.approx(1.5), result
    assert result["swung_up"] and result["success"], result


def test_upright_for_less_than_a_second_at_the_end_is_not_a_swing_up():
    phi = hanging_then_upright(STEPS + 1 - (HOLD - 1))  # 199 upright states at the end
    result = metrics(trajectory(phi))
    assert not result["swung_up"] and not result["success"], result
    assert math.isnan(result["swing_up_time"]) and math.isnan(result["arm_rmse"]), result
    exactly_one_second = metrics(trajectory(hanging_then_upright(STEPS + 1 - HOLD)))
    assert exactly_one_second["swing_up_time"] == pytest.approx((STEPS + 1 - HOLD) * PERIOD), exactly_one_second


def test_wrapped_angle_near_two_pi_counts_as_upright():
    result = metrics(trajectory(hanging_then_upright(400, upright_value=2 * math.pi - 0.05)))
    assert result["swing_up_time"] == pytest.approx(2.0), result


def test_a_fall_after_swing_up_fails_even_if_caught_again():
    phi = hanging_then_upright(100)
    phi[400:450] = 1.0  # swung up at 0.5 s (1.5 s held), falls, is balanced again from 2.25 s to the end
    result = metrics(trajectory(phi))
    assert result["swung_up"] and result["swing_up_time"] == pytest.approx(0.5), result
    assert not result["success"], result


def test_arm_beyond_travel_fails_and_is_reported():
    arm = torch.zeros(STEPS + 1, dtype=torch.float64)
    arm[50] = 1.1  # beyond pi/3 once, during the swing-up
    result = metrics(trajectory(hanging_then_upright(100), arm))
    assert result["swung_up"] and not result["success"] and result["left_arm_travel"], result
    assert result["max_abs_arm_angle"] == pytest.approx(1.1), result


def test_rmse_after_swing_up_ignores_the_swing():
    phi = hanging_then_upright(100)
    phi[100:] = 0.01 * (-1.0) ** torch.arange(STEPS + 1 - 100)  # +-0.01 rad around upright
    arm = torch.full((STEPS + 1,), 0.9, dtype=torch.float64)
    arm[100:] = 0.3
    result = metrics(trajectory(phi, arm))
    assert result["pendulum_rmse"] == pytest.approx(0.01), result
    assert result["arm_rmse"] == pytest.approx(0.3), result
    assert result["max_abs_arm_angle"] == pytest.approx(0.9), result
    # arm overshoot: the largest |theta| after swing-up as a share of the +-pi/3 travel
    assert result["arm_overshoot"] == pytest.approx(100 * 0.3 / (math.pi / 3)), result


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_pendulum_overshoot_is_the_swing_past_upright_over_the_swing_up_step(side):
    phi = hanging_then_upright(100)
    phi[100:150] = side * torch.linspace(0.15, 0.0, 50, dtype=torch.float64)  # arrives from `side`
    phi[150:200] = -side * 0.01 * math.pi  # swings 1 % of pi past upright
    phi[200:] = side * 0.002  # settles slightly on the arrival side: not an overshoot
    phi[400] = side * 0.1
    result = metrics(trajectory(phi))
    assert result["pendulum_overshoot"] == pytest.approx(1.0), result


def test_no_overshoot_when_the_pendulum_never_crosses_upright():
    phi = hanging_then_upright(100, upright_value=0.05)
    result = metrics(trajectory(phi))
    assert result["pendulum_overshoot"] == 0.0, result


def test_effort_and_chattering_of_a_bang_bang_voltage():
    voltages = 12.0 * (-1.0) ** torch.arange(STEPS, dtype=torch.float64).unsqueeze(0)
    result = metrics(trajectory(hanging_then_upright(100)), voltages)
    assert result["rms_voltage"] == pytest.approx(12.0), result
    assert result["chattering"] == pytest.approx(24.0), result
    smooth = torch.linspace(0.0, 9.99, STEPS, dtype=torch.float64).unsqueeze(0)  # 0.01 V per step
    assert metrics(trajectory(hanging_then_upright(100)), smooth)["chattering"] == pytest.approx(0.01)


def test_states_after_the_episode_ended_do_not_count():
    arm = torch.zeros(STEPS + 1, dtype=torch.float64)
    arm[301] = 1.2  # the step that left the hardware travel
    arm[302:] = 5.0  # an auto-reset's rows: not this episode
    done = torch.zeros(1, STEPS, dtype=torch.bool)
    done[0, 300] = True
    valid = valid_from_done(done)
    assert valid[0, :302].all() and not valid[0, 302:].any()
    voltages = torch.zeros(1, STEPS, dtype=torch.float64)
    voltages[0, :301] = 3.0
    voltages[0, 301:] = 100.0
    result = metrics(trajectory(hanging_then_upright(50), arm), voltages, valid=valid)
    assert result["terminated"] and not result["success"], result
    assert result["max_abs_arm_angle"] == pytest.approx(1.2), result
    assert result["rms_voltage"] == pytest.approx(3.0), result
    assert result["chattering"] == 0.0, result


def test_swing_up_index_batched_and_never():
    phi = torch.stack([hanging_then_upright(10), hanging_then_upright(STEPS + 1)])
    assert swing_up_index(phi, HOLD).tolist() == [10, -1]


def test_aggregate_median_worst_and_rates():
    per_episode = {
        "success": torch.tensor([True, True, False, True]),
        "swung_up": torch.tensor([True, True, False, True]),
        "terminated": torch.tensor([False, False, True, False]),
        "left_arm_travel": torch.tensor([False, False, True, False]),
    }
    for name in ("swing_up_time", "arm_rmse", "pendulum_rmse", "arm_overshoot", "pendulum_overshoot"):
        per_episode[name] = torch.tensor([1.0, 3.0, math.nan, 2.0], dtype=torch.float64)
    for name in ("max_abs_arm_angle", "rms_voltage", "chattering"):
        per_episode[name] = torch.tensor([1.0, 2.0, 4.0, 3.0], dtype=torch.float64)
    for name in STEADY_STATE_METRICS:  # NaN for the terminated episode
        per_episode[name] = torch.tensor([0.5, 1.5, math.nan, 1.0], dtype=torch.float64)
    summary = aggregate(per_episode)
    assert summary["success"]["rate"] == 0.75
    assert summary["swing_up_time"] == {"median": 2.0, "worst": 3.0, "episodes": 3}
    assert summary["rms_voltage"] == {"median": 2.5, "worst": 4.0, "episodes": 4}
    assert summary["steady_arm_rmse"] == {"median": 1.0, "worst": 1.5, "episodes": 3}
    assert summary["limit_cycle_frequency"] == {"median": 1.0, "worst": 1.5, "episodes": 3}  # worst: the max


# Steady state: the last 2 s (400 states / voltages) of the 5 s episodes.
WINDOW = 400
FREQUENCY = 5.0  # Hz: 10 whole periods in the window


def balancing(first_part_scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """States [1, 1001, 5] and voltages [1, 1000] whose last 2 s are theta = 0.1 + 0.05 sin(2 pi 5 t),
    phi = 0.01 sin(2 pi 5 t) and V = 3 + 2 sin(2 pi 5 t); the first 3 s are a swing-up (scaled)."""
    t = torch.arange(STEPS + 1, dtype=torch.float64) * PERIOD  # states at k Ts, voltages from k Ts
    wave = torch.sin(2 * math.pi * FREQUENCY * t)
    phi = first_part_scale * hanging_then_upright(100, upright_value=0.01)
    arm = first_part_scale * 0.3 * torch.cos(7 * t)
    voltage = first_part_scale * 6.0 * torch.sign(torch.sin(40 * t[:STEPS]))
    phi[-WINDOW:] = 0.01 * wave[-WINDOW:]
    arm[-WINDOW:] = 0.1 + 0.05 * wave[-WINDOW:]
    voltage[-WINDOW:] = 3.0 + 2.0 * wave[STEPS - WINDOW : STEPS]
    return trajectory(phi, arm), voltage.unsqueeze(0)


def test_steady_state_of_a_limit_cycle():
    states, voltages = balancing()
    assert voltages.shape == (1, STEPS)
    result = metrics(states, voltages)
    assert result["steady_arm_rmse"] == pytest.approx(math.sqrt(0.1**2 + 0.05**2 / 2), rel=1e-3), result
    assert result["steady_arm_offset"] == pytest.approx(0.1, rel=1e-3), result
    assert result["steady_pendulum_rmse"] == pytest.approx(0.01 / math.sqrt(2), rel=1e-3), result
    assert result["steady_voltage_std"] == pytest.approx(2 / math.sqrt(2), rel=1e-3), result
    assert result["limit_cycle_amplitude"] == pytest.approx(2.0, rel=1e-3), result
    assert result["limit_cycle_frequency"] == pytest.approx(FREQUENCY), result


def test_steady_state_pendulum_angle_is_wrapped():
    states, voltages = balancing()
    states[0, :, 1] += 2 * math.pi
    assert metrics(states, voltages)["steady_pendulum_rmse"] == pytest.approx(0.01 / math.sqrt(2), rel=1e-3)


def test_the_first_three_seconds_do_not_affect_the_steady_state():
    reference = metrics(*balancing())
    changed = metrics(*balancing(first_part_scale=-3.0))
    assert changed["swing_up_time"] != reference["swing_up_time"] or changed["rms_voltage"] != reference["rms_voltage"]
    for name in STEADY_STATE_METRICS:
        assert changed[name] == pytest.approx(reference[name], rel=1e-12, abs=1e-15), name


def test_constant_voltage_has_no_spread_and_no_limit_cycle_frequency():
    states, _ = balancing()
    voltages = torch.full((1, STEPS), 4.5, dtype=torch.float64)
    result = metrics(states, voltages)
    assert result["steady_voltage_std"] == pytest.approx(0.0, abs=1e-12), result
    assert result["limit_cycle_amplitude"] == pytest.approx(0.0, abs=1e-12), result
    assert math.isnan(result["limit_cycle_frequency"]), result
    assert result["steady_arm_offset"] == pytest.approx(0.1, rel=1e-3), result


def test_a_terminated_episode_has_no_steady_state():
    states, voltages = balancing()
    done = torch.zeros(1, STEPS, dtype=torch.bool)
    done[0, 700] = True  # ends inside the last 2 s
    result = metrics(states, voltages, valid=valid_from_done(done), terminated=torch.tensor([True]))
    assert result["terminated"], result
    for name in STEADY_STATE_METRICS:
        assert math.isnan(result[name]), (name, result)
    # terminated on the very last step: every state is valid, still no steady state
    last_step = metrics(states, voltages, terminated=torch.tensor([True]))
    assert all(math.isnan(last_step[name]) for name in STEADY_STATE_METRICS), last_step


def test_steady_state_is_batched_and_nan_for_an_episode_shorter_than_the_window():
    states, voltages = balancing()
    batch_states, batch_voltages = states.repeat(2, 1, 1), voltages.repeat(2, 1)
    batch_voltages[1] = 0.0
    result = episode_metrics(batch_states, batch_voltages, PERIOD)
    assert result["limit_cycle_amplitude"].tolist() == pytest.approx([2.0, 0.0], abs=1e-9)
    assert result["limit_cycle_frequency"][0].item() == pytest.approx(FREQUENCY)
    assert math.isnan(result["limit_cycle_frequency"][1].item())
    short = steady_state_metrics(states[:, -300:], voltages[:, -299:], PERIOD, torch.ones(1, 300, dtype=torch.bool))
    assert set(short) == set(STEADY_STATE_METRICS)
    assert all(math.isnan(value.item()) for value in short.values()), short


def test_steady_state_window_is_a_keyword():
    states, voltages = balancing()
    # the last 1 s: still 5 whole periods of the same limit cycle
    result = metrics(states, voltages, steady_state_time=1.0)
    assert result["limit_cycle_frequency"] == pytest.approx(FREQUENCY), result
    assert result["steady_arm_offset"] == pytest.approx(0.1, rel=1e-3), result


def test_every_metric_has_a_label_and_a_table_row():
    assert set(LABELS) == set(METRICS)
    states, voltages = balancing()
    table = format_table(aggregate(episode_metrics(states, voltages, PERIOD)), "title")
    for name in METRICS:
        assert LABELS[name] in table, name
