"""The seed's networks (Section III.B, Figs. 5-6) and the one thing we add: LayerNorm in the critics."""

import torch
from omegaconf import OmegaConf
from torch import nn
from torchrl.data import Bounded

from rip_torchrl.config import compose_config
from rip_torchrl.rl.agents import make_actor, make_critic
from rip_torchrl.rl.settings import Settings


def _layers(module: nn.Module) -> list[str]:
    return [type(layer).__name__ for layer in module.modules() if not list(layer.children())]


def _settings(*overrides: str) -> Settings:
    return Settings.from_config(compose_config(list(overrides)))


def test_the_actor_is_the_seeds_64_64_relu_tanh_network():
    algo = _settings().algo
    actor = make_actor(algo, Bounded(-1.0, 1.0, (1,)))
    assert _layers(actor) == ["Linear", "ReLU", "Linear", "ReLU", "Linear", "Tanh"]
    assert [layer.in_features for layer in actor.modules() if isinstance(layer, nn.Linear)] == [7, 64, 64]


def test_default_critics_normalize_each_hidden_layer():
    critic = make_critic(_settings().algo)
    assert _layers(critic) == ["Linear", "LayerNorm", "ReLU", "Linear", "LayerNorm", "ReLU", "Linear"]
    q = critic.module(torch.randn(5, 7), torch.rand(5, 1) * 2 - 1)
    assert q.shape == (5, 1)


def test_critic_layer_norm_false_gives_the_seeds_critics():
    critic = make_critic(_settings("algo.critic_layer_norm=false").algo)
    assert _layers(critic) == ["Linear", "ReLU", "Linear", "ReLU", "Linear"]
    assert [layer.in_features for layer in critic.modules() if isinstance(layer, nn.Linear)] == [8, 64, 64]


def test_a_config_saved_before_the_key_existed_builds_the_seeds_critics():
    """`resume=` rebuilds a run from its saved config: an old run must get back the critics it trained."""
    cfg = compose_config()
    OmegaConf.set_struct(cfg, False)
    del cfg.algo["critic_layer_norm"]
    critic = make_critic(Settings.from_config(cfg).algo)
    assert "LayerNorm" not in _layers(critic)
