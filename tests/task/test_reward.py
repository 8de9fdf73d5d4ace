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
    states, _ = ResetDistribution().sample(torch.Size([20000]), torch.Generator().manual_seed(0), torch.float64)
    theta, phi = states[:, 0], states[:, 1]
    assert theta.min() >= -math.pi / 4 and theta.max() <= math.pi / 4
    assert phi.min() >= 3 * math.pi / 4 and phi.max() <= 5 * math.pi / 4
    assert theta.mean().abs() < 0.02 and (phi.mean() - math.pi).abs() < 0.02
    assert (states[:, 2:] == 0).all()


def _shaping_reward(previous_state, state, weight):
    from rip_torchrl.plant.dynamics import coefficients
    from rip_torchrl.plant.params import load_plant

    k = coefficients(load_plant("seed_rip"), dtype=torch.float64)
    k = type(k)(*(value.expand(len(state)) for value in k))
    zeros = torch.zeros(len(state), 1, dtype=torch.float64)
    weights = RewardWeights(0, 0, 0, 0, 0, 0, baseline=0.0, energy_shaping=weight)
    return SwingUpReward(weights)(state, zeros, zeros, zeros.bool(), previous_state, k)


def test_energy_shaping_pays_the_energy_gained_toward_upright():
    hanging = torch.tensor([[0.0, math.pi, 0.0, 0.0, 0.0]], dtype=torch.float64)
    horizontal = torch.tensor([[0.0, math.pi / 2, 0.0, 0.0, 0.0]], dtype=torch.float64)
    upright = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    # |E| falls from 2 (hanging) to 1 (horizontal at rest) to 0 (upright at rest).
    assert _shaping_reward(hanging, horizontal, 3.0).item() == pytest.approx(3.0)
    assert _shaping_reward(horizontal, upright, 3.0).item() == pytest.approx(3.0)
    assert _shaping_reward(upright, hanging, 3.0).item() == pytest.approx(-6.0)


def test_energy_shaping_telescopes_over_a_trajectory():
    generator = torch.Generator().manual_seed(0)
    states = torch.randn(50, 5, generator=generator, dtype=torch.float64) * 3.0
    steps = _shaping_reward(states[:-1], states[1:], 2.0)
    whole = _shaping_reward(states[:1], states[-1:], 2.0)
    assert steps.sum().item() == pytest.approx(whole.item())


def test_energy_shaping_off_needs_no_previous_state():
    assert _reward(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="energy_shaping needs the previous state"):
        _reward(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, RewardWeights(0, 0, 0, 0, 0, 0, energy_shaping=1.0))


GATED = RewardWeights(0.1, 0.2, 0.001, 0.002, 0.01, 0.01, baseline=1.0, baseline_arm_angle=1.0,
                      baseline_arm_velocity=2.0, upright_arm_angle=0.4, upright_arm_velocity=0.03,
                      upright_pendulum_velocity=0.05, upright_action=0.04, upright_action_change=0.09)  # fmt: skip


@pytest.mark.parametrize(("phi", "gate"), [(0.0, 1.0), (math.pi / 2, 1 / 16), (math.pi, 0.0), (-0.5, None)])
def test_the_upright_costs_grow_with_the_gate_from_nothing_hanging_to_all_upright(phi, gate):
    gate = ((1 + math.cos(phi)) / 2) ** 4 if gate is None else gate
    arm, action, change = 0.1 + 0.4 * gate, 0.01 + 0.04 * gate, 0.01 + 0.09 * gate
    arm_velocity, pendulum_velocity = 0.001 + 0.03 * gate, 0.002 + 0.05 * gate
    expected = 1.0 - (arm * 0.25 + 0.2 * wrap_angle(torch.tensor(phi)).item() ** 2 + arm_velocity * 1.5**2
                      + pendulum_velocity * 3.0**2 + action * 0.25 + change * 0.49)  # fmt: skip
    assert _reward(0.5, phi, 1.5, -3.0, 0.5, -0.2, weights=GATED) == pytest.approx(expected)


def test_the_precision_bonus_pays_its_weight_for_a_still_pendulum_over_a_centred_arm():
    weights = RewardWeights(0, 0, 0, 0, 0, 0, baseline=0.0, precision_bonus=0.5, precision_pendulum_angle=0.02,
                            precision_arm_angle=0.1)  # fmt: skip
    assert _reward(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, weights) == pytest.approx(0.5)
    assert _reward(0.0, 2 * math.pi, 0.0, 0.0, 0.0, 0.0, weights) == pytest.approx(0.5)  # phi wrapped
    # Half of it where (phi / s_phi)^2 + (theta / s_theta)^2 = ln 2, whichever angle is off.
    half = math.sqrt(math.log(2.0))
    assert _reward(0.0, 0.02 * half, 0.0, 0.0, 0.0, 0.0, weights) == pytest.approx(0.25)
    assert _reward(-0.1 * half, 0.0, 0.0, 0.0, 0.0, 0.0, weights) == pytest.approx(0.25)
    assert _reward(0.0, math.pi, 0.0, 0.0, 0.0, 0.0, weights) == pytest.approx(0.0, abs=1e-12)  # hanging


@pytest.mark.parametrize("name", ["precision_pendulum_angle", "precision_arm_angle"])
def test_a_precision_width_of_zero_is_a_clear_error(name):
    with pytest.raises(ValueError, match=f"reward.{name} = 0.0: a width must be > 0"):
        RewardWeights(0, 0, 0, 0, 0, 0, **{name: 0.0})


@pytest.mark.parametrize("gamma", [0.99, 0.995])
def test_hanging_for_ever_is_worth_the_discounted_reward_of_a_still_hanging_pendulum(gamma):
    """The value crashing the arm must stay below: a hanging, still pendulum over a centred arm, forever."""
    step = _reward(0.0, math.pi, 0.0, 0.0, 0.0, 0.0)
    assert WEIGHTS.hanging_value(gamma) == pytest.approx(step / (1.0 - gamma))


def test_the_default_termination_pays_less_than_hanging_at_gamma_0_99_and_more_at_0_995():
    """reward=default's -150: below hanging for ever at 0.99 (-97.4), above it at 0.995 (-194.8), where an
    agent that cannot swing up learns to crash the arm instead (BENCHMARKS.md, the longer-horizon rows)."""
    weights = RewardWeights(0.1, 0.2, 0.001, 0.001, 0.01, 0.01, termination=-150.0)
    assert weights.termination < weights.hanging_value(0.99)
    assert weights.termination > weights.hanging_value(0.995)
