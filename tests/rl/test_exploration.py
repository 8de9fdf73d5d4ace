"""Exploration noise as the collector applies it: white Gaussian, or OU held over its correlation time."""

import pytest
import torch
from torchrl.collectors import Collector

from rip_torchrl.config import compose_config
from rip_torchrl.rl.agents import make_actor, make_exploration_policy
from rip_torchrl.rl.settings import Settings
from rip_torchrl.train import make_training_env


def _noise(exploration: str) -> torch.Tensor:
    """[envs, steps] actions of a zero actor: the noise itself, restarted at each reset."""
    torch.manual_seed(0)
    overrides = [
        f"algo.exploration={exploration}",
        "algo.exploration_sigma=0.2",
        "algo.exploration_correlation_steps=20",
    ]
    cfg = compose_config(overrides)
    settings = Settings.from_config(cfg)
    env = make_training_env(cfg, num_envs=8, seed=0)
    actor = make_actor(settings.algo, env.action_spec_unbatched)
    for parameter in actor.parameters():
        parameter.data.zero_()
    policy = make_exploration_policy(settings.algo, actor, env.action_spec_unbatched)
    collector = Collector(env, policy, frames_per_batch=8 * 200, total_frames=8 * 200)
    batch = next(iter(collector))
    collector.shutdown()
    return batch["action"][..., 0]


def _correlation(noise: torch.Tensor, lag: int) -> float:
    return torch.corrcoef(torch.stack([noise[:, :-lag].flatten(), noise[:, lag:].flatten()]))[0, 1].item()


@pytest.mark.parametrize(("exploration", "lag_1", "lag_20"), [("gaussian", (-0.1, 0.1), (-0.1, 0.1)),
                                                              ("ou", (0.9, 1.0), (0.15, 0.6))])  # fmt: skip
def test_noise_std_and_correlation(exploration, lag_1, lag_20):
    noise = _noise(exploration)
    std, r1, r20 = noise.std().item(), _correlation(noise, 1), _correlation(noise, 20)
    print(f"{exploration}: std {std:.3f}, correlation lag 1 {r1:.3f}, lag 20 {r20:.3f}")
    assert 0.14 < std < 0.26, f"{exploration}: std {std}"
    assert lag_1[0] < r1 < lag_1[1], f"{exploration}: lag-1 correlation {r1}"
    assert lag_20[0] < r20 < lag_20[1], f"{exploration}: lag-20 correlation {r20}"
