"""The seed's networks (Section III.B, Figs. 5-6) and the one thing we add: LayerNorm in the critics."""

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded

from rip_torchrl.config import ConfigError, compose_config
from rip_torchrl.envs.rotary_pendulum import PRIVILEGED_DIM
from rip_torchrl.rl.agents import UPRIGHT_AT_REST, ZeroAtUpright, deployable_network, make_actor, make_critic, make_loss
from rip_torchrl.rl.settings import Settings, migrate_run_config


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
    q = critic.module(torch.randn(5, 7), torch.randn(5, PRIVILEGED_DIM), torch.rand(5, 1) * 2 - 1)
    assert q.shape == (5, 1)


def test_the_default_critics_also_read_the_privileged_state_the_actor_never_does():
    """Asymmetric actor-critic: the critics see the true state, parameters and latency; the actor (the
    exported network) reads the 7-value observation only, also inside the loss."""
    algo = _settings().algo
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic = make_actor(algo, spec), make_critic(algo)
    assert algo.critic_privileged and actor.in_keys == ["observation"]
    assert critic.in_keys == ["observation", "privileged", "action"]
    first_layer = next(layer for layer in critic.modules() if isinstance(layer, nn.Linear))
    assert first_layer.in_features == 7 + PRIVILEGED_DIM + 1
    loss, _ = make_loss(algo, actor, critic, spec)
    sample = TensorDict({"observation": torch.randn(4, 7), "privileged": torch.randn(4, PRIVILEGED_DIM)}, [4])
    action = loss.actor_network(sample.clone())["action"]
    sample["privileged"] = torch.randn(4, PRIVILEGED_DIM) * 100
    torch.testing.assert_close(loss.actor_network(sample.clone())["action"], action)


def test_critic_layer_norm_false_gives_the_seeds_critics():
    critic = make_critic(_settings("algo.critic_layer_norm=false", "algo.critic_privileged=false").algo)
    assert _layers(critic) == ["Linear", "ReLU", "Linear", "ReLU", "Linear"]
    assert [layer.in_features for layer in critic.modules() if isinstance(layer, nn.Linear)] == [8, 64, 64]


def test_a_config_saved_before_the_key_existed_builds_the_seeds_critics():
    """`resume=` rebuilds a run from its saved config (migrated): an old run must get back the critics it trained."""
    cfg = compose_config()
    OmegaConf.set_struct(cfg, False)
    del cfg.algo["critic_layer_norm"]
    critic = make_critic(Settings.from_config(migrate_run_config(cfg)).algo)
    assert "LayerNorm" not in _layers(critic)


def test_critics_may_be_wider_than_the_exported_actor():
    algo = _settings("algo.critic_hidden_sizes=[256,256]").algo
    actor, critic = make_actor(algo, Bounded(-1.0, 1.0, (1,))), make_critic(algo)
    widths = [layer.out_features for layer in critic.modules() if isinstance(layer, nn.Linear)]
    assert widths == [256, 256, 1]
    assert [layer.out_features for layer in actor.modules() if isinstance(layer, nn.Linear)] == [64, 64, 1]


def test_a_layer_width_below_one_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"critic_hidden_sizes = \[0, 64\]"):
        _settings("algo.critic_hidden_sizes=[0,64]")


def test_a_zero_at_upright_actor_outputs_exactly_0_v_at_the_goal_and_its_trunk_shifted_elsewhere():
    """The goal (upright, at rest, after 0 V) is every rig's equilibrium at 0 V: the actor outputs exactly 0
    there, and everywhere else its trunk's output minus one constant, so the deployed MLP is the same."""
    algo = _settings("algo.actor_zero_at_upright=true").algo
    torch.manual_seed(0)
    actor = make_actor(algo, Bounded(-1.0, 1.0, (1,)))
    goal = torch.tensor([UPRIGHT_AT_REST])
    assert UPRIGHT_AT_REST == (0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    with torch.no_grad():
        assert actor.module(goal).abs().item() < 1e-7
        trunk = actor.module[0].trunk
        assert trunk(goal).abs().item() > 1e-3  # a random trunk is not centred by itself
        observations = torch.randn(50, 7)
        torch.testing.assert_close(actor.module(observations), torch.tanh(trunk(observations) - trunk(goal)))


def test_a_zero_at_upright_actors_last_bias_gets_exactly_no_gradient():
    """The goal shift cancels the trunk's last bias, so its true gradient is 0; computed as the difference of
    two sums it is rounding noise, which Adam scales up to lr-sized steps (a random walk, and stacked agents
    that drift from separate ones). It must be exactly 0."""
    algo = _settings("algo.actor_zero_at_upright=true").algo
    torch.manual_seed(2)
    actor = make_actor(algo, Bounded(-1.0, 1.0, (1,)))
    actor.module(torch.randn(128, 7)).square().mean().backward()
    trunk = actor.module[0].trunk
    last = [module for module in trunk.modules() if isinstance(module, nn.Linear)][-1]
    assert torch.equal(last.bias.grad, torch.zeros_like(last.bias))
    assert last.weight.grad.abs().sum() > 0


def test_the_deployable_network_of_a_zero_at_upright_actor_is_the_plain_mlp_with_its_last_bias_moved():
    algo = _settings("algo.actor_zero_at_upright=true").algo
    torch.manual_seed(1)
    network = make_actor(algo, Bounded(-1.0, 1.0, (1,))).module
    plain = deployable_network(network)
    assert _layers(plain) == ["Linear", "ReLU", "Linear", "ReLU", "Linear", "Tanh"]
    observations = torch.cat((torch.tensor([UPRIGHT_AT_REST]), torch.randn(200, 7)))
    with torch.no_grad():
        torch.testing.assert_close(plain(observations), network(observations), atol=1e-6, rtol=0)
        assert plain(observations[:1]).abs().item() < 1e-6
    # the actor itself is untouched: the fold works on a copy
    assert deployable_network(network) is not network and isinstance(network[0], ZeroAtUpright)


def test_the_default_actor_is_deployed_as_it_is():
    network = make_actor(_settings().algo, Bounded(-1.0, 1.0, (1,))).module
    assert deployable_network(network) is network


def test_a_run_saved_before_the_goal_shift_existed_builds_the_actor_it_trained():
    cfg = compose_config(["algo.actor_zero_at_upright=true"])
    OmegaConf.set_struct(cfg, False)
    del cfg.algo["actor_zero_at_upright"]
    actor = make_actor(Settings.from_config(migrate_run_config(cfg)).algo, Bounded(-1.0, 1.0, (1,)))
    assert not isinstance(actor.module[0], ZeroAtUpright)


def test_the_goal_shift_is_refused_for_sacs_stochastic_actor_naming_the_key():
    with pytest.raises(ConfigError, match="actor_zero_at_upright: for the deterministic actors"):
        _settings("algo=sac", "algo.actor_zero_at_upright=true")
