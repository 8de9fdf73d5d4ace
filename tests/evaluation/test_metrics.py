"""Table III metrics on hand-made trajectories whose answers are known by construction."""

from __future__ import annotations

import math

import pytest
import torch

from rip_torchrl.evaluation.metrics import aggregate, episode_metrics, swing_up_index, valid_from_done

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
    summary = aggregate(per_episode)
    assert summary["success"]["rate"] == 0.75
    assert summary["swing_up_time"] == {"median": 2.0, "worst": 3.0, "episodes": 3}
    assert summary["rms_voltage"] == {"median": 2.5, "worst": 4.0, "episodes": 4}
