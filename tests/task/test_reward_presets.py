"""The reward presets against the seed's stopping rule (window mean return >= 860, docs/reward.md)."""

import math

import pytest
import torch

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.control.baseline import EnergySwingUpLQR
from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.task.reward import RewardWeights
from rip_torchrl.task.success import swing_up_success

STOP_RETURN = 860.0
EPISODE_STEPS = 1000
PERIOD = 0.005


def _weights(preset: str) -> RewardWeights:
    return build_dataclass(RewardWeights, compose_config([f"reward={preset}"]).reward, "reward")


def _swing_up_cost_floor(weights: RewardWeights) -> float:
    """Least cost of climbing from |phi| = pi to 0.2: a2 phi^2 + a4 dphi^2 >= 2 sqrt(a2 a4) |phi dphi|."""
    return 2 * math.sqrt(weights.pendulum_angle * weights.pendulum_velocity) * (math.pi**2 - 0.04) / 2 / PERIOD


def test_mathworks_weights_cannot_reach_the_stopping_return_from_hanging():
    weights = _weights("mathworks_qube")
    best_possible = EPISODE_STEPS * weights.baseline - _swing_up_cost_floor(weights)
    print(f"mathworks_qube: best possible return of a swing-up from hanging {best_possible:.0f}")
    assert best_possible < STOP_RETURN


def test_default_weights_leave_room_for_a_swing_up():
    weights = _weights("default")
    best_possible = EPISODE_STEPS * weights.baseline - _swing_up_cost_floor(weights)
    assert best_possible > STOP_RETURN + 100


@pytest.mark.parametrize("policy", ["zero", "random"])
def test_default_weights_score_failures_far_below_the_stopping_return(policy):
    env = make_base_env(compose_config(), batch_size=(50,), seed=0)
    generator = torch.Generator().manual_seed(0)

    def act(td):
        if policy == "zero":
            return td.set("action", torch.zeros(50, 1))
        return td.set("action", torch.rand(50, 1, generator=generator) * 2 - 1)

    rollout = env.rollout(EPISODE_STEPS, policy=act, break_when_any_done=False)
    done = rollout["next", "done"].squeeze(-1)
    alive = torch.cumsum(done.int(), dim=-1) - done.int() == 0
    returns = (rollout["next", "reward"].squeeze(-1) * alive).sum(-1)
    print(f"default reward, {policy} policy: median return {returns.median():.0f}, max {returns.max():.0f}")
    assert returns.max() < STOP_RETURN - 100


def test_default_weights_pay_a_paper_level_swing_up_above_the_stopping_return():
    # The classical baseline swings up in ~2.1 s on seed_rip, the paper's TD3 in 2.24 s.
    env = make_base_env(compose_config(["env.dtype=float64"]), batch_size=(32,), seed=1)
    controller = EnergySwingUpLQR(env.plant, env.period, env.simulator)
    rollout = env.rollout(EPISODE_STEPS, policy=lambda td: td.set("action", controller(td["state"])))
    success = swing_up_success(rollout["next", "state"])
    returns = rollout["next", "reward"].sum((-2, -1))
    print(f"default reward, baseline: success {success.float().mean():.2f}, median return {returns.median():.0f}")
    assert success.float().mean() >= 0.9
    assert returns[success].median() > STOP_RETURN


def test_default_per_step_reward_is_positive_inside_the_arm_travel():
    weights = _weights("default")
    worst_hanging_step = weights.baseline - weights.pendulum_angle * math.pi**2 - weights.arm_angle * (math.pi / 3) ** 2
    assert worst_hanging_step > 0
