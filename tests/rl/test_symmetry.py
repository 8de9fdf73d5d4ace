"""The mirror (theta, phi, u) -> (-theta, -phi, -u): the plant and every reward term keep it, and the
mini-batch augmentation applies it to exactly the rows it draws."""

import math

import pytest
import torch
from tensordict import TensorDict

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.plant.dynamics import coefficients
from rip_torchrl.plant.simulator import Simulator
from rip_torchrl.rl.settings import Settings
from rip_torchrl.rl.symmetry import OBSERVATION_MIRROR, mirror_fraction, mirror_rows
from rip_torchrl.task.reward import RewardWeights, SwingUpReward
from rip_torchrl.train import make_training_env, transition_keys

STATE_MIRROR = torch.tensor([-1.0, -1.0, -1.0, -1.0, -1.0], dtype=torch.float64)  # theta, phi, rates, current


@pytest.mark.parametrize("plant", ["seed_plant", "qube_plant"])
def test_the_mirrored_state_and_voltage_give_the_mirrored_next_state(plant, request):
    params = request.getfixturevalue(plant)
    simulator = Simulator(params)
    k = coefficients(params, dtype=torch.float64)
    generator = torch.Generator().manual_seed(0)
    state = (torch.rand(64, 5, generator=generator, dtype=torch.float64) - 0.5) * torch.tensor(
        [2.0, 2 * math.pi, 20.0, 40.0, 2.0], dtype=torch.float64
    )
    voltage = (torch.rand(64, generator=generator, dtype=torch.float64) - 0.5) * 2 * params.motor.max_voltage
    for _ in range(20):
        mirrored = simulator.step(state * STATE_MIRROR, -voltage, k)
        state = simulator.step(state, voltage, k)
        torch.testing.assert_close(mirrored, state * STATE_MIRROR, rtol=0, atol=1e-12)


def _transitions(*overrides: str) -> TensorDict:
    cfg = compose_config(["env=sim2real", *overrides])
    settings = Settings.from_config(cfg)
    env = make_training_env(cfg, num_envs=4, seed=0)
    with torch.no_grad():
        rollout = env.rollout(50, break_when_any_done=False)
    return rollout.reshape(-1).select(*transition_keys(settings.algo), ("next", "privileged"))


def test_every_reward_term_is_even_in_the_mirror(seed_plant):
    """The default reward (gated), with the precision bonus and the energy shaping switched on as well."""
    cfg = compose_config(["+reward.precision_bonus=0.5", "+reward.energy_shaping=20"])
    reward = SwingUpReward(build_dataclass(RewardWeights, cfg.reward, "reward"))
    generator = torch.Generator().manual_seed(1)
    states = [(torch.rand(256, 5, generator=generator, dtype=torch.float64) - 0.5) * 4 for _ in range(2)]
    action, previous = (torch.rand(256, 1, generator=generator, dtype=torch.float64) * 2 - 1 for _ in range(2))
    k = coefficients(seed_plant, dtype=torch.float64)
    terminated = torch.zeros(256, 1, dtype=torch.bool)
    plain = reward(states[1], action, previous, terminated, states[0], k)
    mirrored = reward(states[1] * STATE_MIRROR, -action, -previous, terminated, states[0] * STATE_MIRROR, k)
    torch.testing.assert_close(mirrored, plain, rtol=0, atol=1e-12)


def test_a_mirrored_transition_flips_the_odd_entries_and_keeps_the_reward():
    batch = _transitions()
    rows = torch.zeros(batch.shape, dtype=torch.bool)
    rows[::3] = True
    mirrored = mirror_rows(batch.clone(), rows)
    signs = torch.tensor(OBSERVATION_MIRROR)
    for key in ("observation", ("next", "observation")):
        torch.testing.assert_close(mirrored[key][rows], batch[key][rows] * signs, rtol=0, atol=0)
        torch.testing.assert_close(mirrored[key][~rows], batch[key][~rows], rtol=0, atol=0)
    torch.testing.assert_close(mirrored["action"][rows], -batch["action"][rows], rtol=0, atol=0)
    privileged, flipped = batch["next", "privileged"][rows], mirrored["next", "privileged"][rows]
    torch.testing.assert_close(flipped[:, 7:], privileged[:, 7:], rtol=0, atol=0)  # parameters and latency
    torch.testing.assert_close(flipped[:, [1, 4]], privileged[:, [1, 4]], rtol=0, atol=0)  # the cosines
    torch.testing.assert_close(flipped[:, [0, 2, 3, 5, 6]], -privileged[:, [0, 2, 3, 5, 6]], rtol=0, atol=0)
    twice = mirror_rows(mirrored.clone(), rows)
    for key in twice.keys(True, True):
        assert torch.equal(twice[key], batch[key]), key


def test_the_augmentation_mirrors_about_its_fraction_and_none_at_zero():
    batch = _transitions()
    untouched = mirror_fraction(batch.clone(), 0.0)
    assert all(torch.equal(untouched[key], batch[key]) for key in batch.keys(True, True))
    half = mirror_fraction(batch.clone(), 0.5, torch.Generator().manual_seed(0))
    flipped = (half["action"] != batch["action"]).flatten()
    assert 0.35 < flipped.float().mean().item() < 0.65


def test_a_fraction_outside_zero_to_one_is_refused():
    with pytest.raises(ValueError, match=r"mirror_fraction = 1.5: expected a fraction in \[0, 1\]"):
        Settings.from_config(compose_config(["replay_buffer.mirror_fraction=1.5"]))
