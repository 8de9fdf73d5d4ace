"""The reward presets against the stopping rule that goes with them (window mean return, docs/reward.md).

`reward=gated` (the training default) and `reward=default` with `train.stop_return=500`, `reward=balance` with 450,
and `reward=seed_scale` with the seed's own 860: in each, an episode that never swings up scores far below
the stopping return and a paper-level swing-up (the classical baseline's 2.1 s) above it. The training default
leaves the window rule off (tests/rl/test_train.py); these are the values a user who turns it on gives it.
"""

import math

import pytest
import torch

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.control.baseline import EnergySwingUpLQR
from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.task.reward import RewardWeights
from rip_torchrl.task.success import swing_up_success

STOP_RETURN = {"gated": 500.0, "balance": 450.0, "default": 500.0, "seed_scale": 860.0, "mathworks_qube": 860.0}
EPISODE_STEPS = 1000
PERIOD = 0.005


def _weights(preset: str) -> RewardWeights:
    return build_dataclass(RewardWeights, compose_config([f"reward={preset}"]).reward, "reward")


def _swing_up_cost_floor(weights: RewardWeights) -> float:
    """Least cost of climbing from |phi| = pi to 0.2: a2 phi^2 + a4 dphi^2 >= 2 sqrt(a2 a4) |phi dphi|."""
    return 2 * math.sqrt(weights.pendulum_angle * weights.pendulum_velocity) * (math.pi**2 - 0.04) / 2 / PERIOD


def _returns(preset: str, policy, batch: int, seed: int, dtype: str = "float32") -> tuple[torch.Tensor, torch.Tensor]:
    """(returns up to the first done, swing-up success) of `policy(td, env)` from seeded resets."""
    cfg = compose_config([f"reward={preset}", "env=default", f"env.dtype={dtype}"])  # the seed's ideal env
    env = make_base_env(cfg, batch_size=(batch,), seed=seed)
    rollout = env.rollout(EPISODE_STEPS, policy=lambda td: policy(td, env), break_when_any_done=False)
    done = rollout["next", "done"].squeeze(-1)
    alive = torch.cumsum(done.int(), dim=-1) - done.int() == 0
    terminated = (rollout["next", "terminated"].squeeze(-1) & alive).any(-1)
    success = swing_up_success(rollout["next", "state"]) & ~terminated
    return (rollout["next", "reward"].squeeze(-1) * alive).sum(-1), success


def test_mathworks_weights_cannot_reach_the_stopping_return_from_hanging():
    weights = _weights("mathworks_qube")
    best_possible = EPISODE_STEPS * weights.baseline - _swing_up_cost_floor(weights)
    print(f"mathworks_qube: best possible return of a swing-up from hanging {best_possible:.0f}")
    assert best_possible < STOP_RETURN["mathworks_qube"]


@pytest.mark.parametrize("preset", ["gated", "balance", "default", "seed_scale"])
def test_weights_leave_room_for_a_swing_up(preset):
    best_possible = EPISODE_STEPS * _weights(preset).baseline - _swing_up_cost_floor(_weights(preset))
    assert best_possible > STOP_RETURN[preset] + 100


@pytest.mark.parametrize("preset", ["gated", "balance", "default", "seed_scale"])
@pytest.mark.parametrize("policy", ["zero", "random"])
def test_failures_score_far_below_the_stopping_return(preset, policy):
    generator = torch.Generator().manual_seed(0)

    def act(td, env):
        if policy == "zero":
            return td.set("action", torch.zeros(50, 1))
        return td.set("action", torch.rand(50, 1, generator=generator) * 2 - 1)

    returns, _ = _returns(preset, act, batch=50, seed=0)
    print(f"reward={preset}, {policy} policy: median return {returns.median():.0f}, max {returns.max():.0f}")
    assert returns.max() < STOP_RETURN[preset] - 100


@pytest.mark.parametrize("preset", ["gated", "balance", "default", "seed_scale"])
def test_a_paper_level_swing_up_scores_above_the_stopping_return(preset):
    # The classical baseline swings up in ~2.1 s on seed_rip, the paper's TD3 in 2.24 s.
    controllers = []  # built once: its LQR design is a Riccati iteration

    def act(td, env):
        if not controllers:
            controllers.append(EnergySwingUpLQR(env.plant, env.period, env.simulator))
        return td.set("action", controllers[0](td["state"]))

    returns, success = _returns(preset, act, batch=32, seed=1, dtype="float64")
    print(f"reward={preset}, baseline: success {success.float().mean():.2f}, median return {returns.median():.0f}")
    assert success.float().mean() >= 0.9
    assert returns[success].median() > STOP_RETURN[preset]


def test_seed_scale_per_step_reward_is_positive_inside_the_arm_travel():
    weights = _weights("seed_scale")
    worst_hanging_step = weights.baseline - weights.pendulum_angle * math.pi**2 - weights.arm_angle * (math.pi / 3) ** 2
    assert worst_hanging_step > 0


def test_default_crashing_the_arm_costs_more_than_hanging_for_ever():
    weights = _weights("default")
    gamma = compose_config().algo.gamma
    worst_hanging_step = weights.baseline - weights.pendulum_angle * math.pi**2 - weights.arm_angle * (math.pi / 3) ** 2
    assert worst_hanging_step < 0
    assert weights.termination < worst_hanging_step / (1 - gamma)


def test_training_defaults_train_on_the_gated_reward():
    cfg = compose_config()
    assert _weights("gated") == build_dataclass(RewardWeights, cfg.reward, "reward")
