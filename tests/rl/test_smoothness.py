"""The action-smoothness penalties: what they compute, that they bound the actor's gain, and their config checks."""

import pytest
import torch

from rip_torchrl.config import ConfigError, compose_config
from rip_torchrl.rl.agents import make_actor
from rip_torchrl.rl.settings import Settings
from rip_torchrl.rl.smoothness import make_smoothness_penalty
from rip_torchrl.train import TRANSITION_KEYS, make_training_env

STD = "[0.01,0.01,0.3,0.01,0.01,0.3,0.0]"


def _setup(spatial: float, temporal: float):
    cfg = compose_config(
        [
            f"algo.smoothness_spatial_weight={spatial}",
            f"algo.smoothness_temporal_weight={temporal}",
            f"algo.smoothness_observation_std={STD}",
        ]
    )
    settings = Settings.from_config(cfg)
    env = make_training_env(cfg, num_envs=4, seed=0)
    torch.manual_seed(0)
    actor = make_actor(settings.algo, env.action_spec_unbatched)
    with torch.no_grad():
        transitions = env.rollout(64, break_when_any_done=False).reshape(-1).select(*TRANSITION_KEYS)
    return settings, actor.module, transitions


def test_zero_weights_add_nothing():
    settings, network, _ = _setup(0.0, 0.0)
    assert make_smoothness_penalty(settings.algo, network) is None


def test_temporal_term_is_the_mean_squared_change_between_consecutive_actions():
    settings, network, sample = _setup(0.0, 2.0)
    penalty = make_smoothness_penalty(settings.algo, network)
    with torch.no_grad():
        expected = 2.0 * (network(sample["next", "observation"]) - network(sample["observation"])).pow(2).mean()
        assert torch.allclose(penalty(sample), expected)


def test_spatial_term_perturbs_each_feature_by_its_std():
    settings, network, sample = _setup(3.0, 0.0)
    penalty = make_smoothness_penalty(settings.algo, network)
    observation = sample["observation"]
    std = torch.tensor(settings.algo.smoothness_observation_std)
    with torch.no_grad():
        torch.manual_seed(7)
        value = penalty(sample)
        torch.manual_seed(7)
        perturbed = observation + torch.randn_like(observation) * std
        expected = 3.0 * (network(perturbed) - network(observation)).pow(2).mean()
    assert torch.allclose(value, expected)
    assert value > 0


def _gain(network, observation: torch.Tensor) -> float:
    """Mean |d action / d observation| over the batch (the policy's local gain)."""
    observation = observation.clone().requires_grad_(True)
    network(observation).sum().backward()
    return observation.grad.abs().sum(-1).mean().item()


def test_minimizing_the_penalty_lowers_the_actor_gain():
    settings, network, sample = _setup(10.0, 1.0)
    with torch.no_grad():  # a steep actor, as TD3 learns one: large output weights
        network[0][-1].weight.mul_(30.0)
    penalty = make_smoothness_penalty(settings.algo, network)
    before = _gain(network, sample["observation"])
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-3)
    for _ in range(200):
        optimizer.zero_grad()
        penalty(sample).backward()
        optimizer.step()
    after = _gain(network, sample["observation"])
    print(f"actor gain sum_j |da/dx_j|: {before:.3f} before, {after:.3f} after 200 penalty steps")
    assert after < 0.5 * before


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("algo.smoothness_spatial_weight=-1.0", "smoothness_spatial_weight"),
        ("algo.smoothness_observation_std=[0.1,0.1]", "smoothness_observation_std"),
    ],
)
def test_bad_settings_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        Settings.from_config(compose_config([override]))


def test_sac_rejects_the_penalty():
    _, network, _ = _setup(1.0, 0.0)
    sac = Settings.from_config(compose_config(["algo=sac", "algo.smoothness_spatial_weight=1.0"])).algo
    with pytest.raises(ValueError, match="deterministic"):
        make_smoothness_penalty(sac, network)
