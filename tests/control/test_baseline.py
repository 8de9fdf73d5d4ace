"""The classical baseline swings up and balances both shipped plants from the default resets."""

from __future__ import annotations

import math

import pytest
import torch

from rip_torchrl.config import compose_config
from rip_torchrl.control.baseline import BaselineGains, EnergySwingUpLQR
from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.task.reward import wrap_angle

RESETS = 32
UPRIGHT = 0.2  # rad: |wrap(phi)| below this counts as balanced
ARM_TRAVEL = math.pi / 3  # rad: also asked of qube_servo2, whose hardware limit is 5 pi / 8


@pytest.mark.parametrize("plant", ["seed_rip", "qube_servo2"])
def test_swings_up_and_balances_every_reset(plant: str) -> None:
    cfg = compose_config([f"plant={plant}", "env=default", "env.dtype=float64"])  # the seed's ideal env
    env = make_base_env(cfg, batch_size=(RESETS,), seed=0)
    controller = EnergySwingUpLQR(env.plant, env.period, env.simulator)
    td = env.reset()
    states, terminated = [], torch.zeros(RESETS, dtype=torch.bool)
    for _ in range(env.max_steps):
        td["action"] = controller(td["state"])
        td = env.step(td)["next"]
        states.append(td["state"])
        terminated |= td["terminated"].squeeze(-1)
    states = torch.stack(states, dim=1)
    upright = wrap_angle(states[..., 1]).abs() < UPRIGHT
    # held[t]: upright at every step from t to the end of the episode
    held = torch.flip(torch.cummin(torch.flip(upright.int(), [1]), dim=1).values, [1]).bool()
    arm = states[..., 0].abs().amax(dim=1)
    success = held[:, -1] & ~terminated & (arm < ARM_TRAVEL)
    swing_up_time = (held.int().argmax(dim=1) + 1) * env.period
    print(
        f"\n{plant}: success {success.double().mean().item():.3f} of {RESETS}, "
        f"swing-up time median {swing_up_time[success].median().item() if success.any() else float('nan'):.3f} s "
        f"max {swing_up_time[success].max().item() if success.any() else float('nan'):.3f} s, "
        f"max |theta| {arm.max().item():.3f} rad"
    )
    assert success.all(), f"{plant}: failed resets {torch.nonzero(~success).flatten().tolist()}"


def test_default_gains_follow_the_plant() -> None:
    env = make_base_env(compose_config(["plant=qube_servo2", "env=default"]), batch_size=(2,), seed=0)
    controller = EnergySwingUpLQR(env.plant, env.period, env.simulator)
    assert controller.gains == BaselineGains.for_plant(env.plant)
    assert controller.gains != BaselineGains()
    action = controller(env.reset()["state"])
    assert action.shape == (2, 1) and action.dtype == torch.float32
    assert bool((action.abs() <= 1.0).all())
