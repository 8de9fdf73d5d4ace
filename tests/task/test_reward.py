"""Eq. 20 reward and the seed's reset distribution."""

import math

import pytest
import torch

from rip_torchrl.task.reset import ResetDistribution
from rip_torchrl.task.reward import RewardWeights, SwingUpReward, wrap_angle

WEIGHTS = RewardWeights(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, baseline=1.0, baseline_arm_angle=1.0, baseline_arm_velocity=2.0)


def _reward(theta, phi, dtheta, dphi, action, previous, weights=WEIGHTS, terminated=False):
    state = torch.tensor([[theta, phi, dtheta, dphi, 0.0]], dtype=torch.float64)
    value = SwingUpReward(weights)(
        state,
        torch.tensor([[action]], dtype=torch.float64),
        torch.tensor([[previous]], dtype=torch.float64),
        torch.tensor([[terminated]]),
    )
    return value.item()


def test_reward_is_eq_20_term_by_term():
    expected = 1.0 - (0.1 * 0.25 + 0.2 * 0.09 + 0.3 * 1.0 + 0.4 * 4.0 + 0.5 * 0.25 + 0.6 * 0.49)
    assert _reward(0.5, 0.3, 1.0, -2.0, 0.5, -0.2) == pytest.approx(expected)


def test_upright_at_rest_earns_the_baseline():
    assert _reward(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(1.0)
    assert _reward(0.0, 2 * math.pi, 0.0, 0.0, 0.0, 0.0) == pytest.approx(1.0)


def test_pendulum_angle_is_wrapped():
    assert _reward(0.0, 2 * math.pi + 0.3, 0.0, 0.0, 0.0, 0.0) == pytest.approx(_reward(0.0, 0.3, 0.0, 0.0, 0.0, 0.0))
    assert _reward(0.0, -0.3, 0.0, 0.0, 0.0, 0.0) == pytest.approx(_reward(0.0, 0.3, 0.0, 0.0, 0.0, 0.0))
    hanging = _reward(0.0, math.pi, 0.0, 0.0, 0.0, 0.0)
    assert hanging == pytest.approx(1.0 - 0.2 * math.pi**2)


def test_baseline_needs_arm_angle_and_speed_inside_bounds():
    assert _reward(1.01, 0.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(-0.1 * 1.01**2)
    assert _reward(0.0, 0.0, 2.01, 0.0, 0.0, 0.0) == pytest.approx(-0.3 * 2.01**2)


def test_termination_reward_is_added_once():
    weights = RewardWeights(0, 0, 0, 0, 0, 0, termination=-50.0)
    assert _reward(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, weights, terminated=True) == pytest.approx(-49.0)


def test_negative_weight_is_rejected():
    with pytest.raises(ValueError, match=r"reward\.pendulum_angle"):
        RewardWeights(0.1, -0.1, 0.1, 0.1, 0.1, 0.1)


def test_wrap_angle_range():
    angles = torch.linspace(-20, 20, 1001)
    wrapped = wrap_angle(angles)
    assert wrapped.min() >= -math.pi and wrapped.max() < math.pi
    torch.testing.assert_close(torch.sin(wrapped), torch.sin(angles), atol=1e-5, rtol=0)


def test_default_reset_is_the_seeds_local_reset_fcn():
    states = ResetDistribution().sample(torch.Size([20000]), torch.Generator().manual_seed(0), torch.float64)
    theta, phi = states[:, 0], states[:, 1]
    assert theta.min() >= -math.pi / 4 and theta.max() <= math.pi / 4
    assert phi.min() >= 3 * math.pi / 4 and phi.max() <= 5 * math.pi / 4
    assert theta.mean().abs() < 0.02 and (phi.mean() - math.pi).abs() < 0.02
    assert (states[:, 2:] == 0).all()
