"""`AveragedActor`: a Polyak average of the weights the actor optimizer trains, and nothing else."""

import pytest
import torch
from tensordict import TensorDict

from rip_torchrl.config import ConfigError, build_dataclass, compose_config
from rip_torchrl.rl.agents import AlgoConfig, actor_parameters, make_actor, make_critic, make_loss
from rip_torchrl.rl.averaging import AveragedActor
from rip_torchrl.train import make_training_env


def _loss(algo_name: str):
    cfg = compose_config([f"algo={algo_name}"])
    algo = build_dataclass(AlgoConfig, cfg.algo, "algo")
    spec = make_training_env(cfg, 1, seed=0).action_spec_unbatched
    actor = make_actor(algo, spec)
    loss, _ = make_loss(algo, actor, make_critic(algo), spec)
    return actor, loss, torch.optim.Adam(actor_parameters(loss), lr=1e-2)


def _trained_weights(loss) -> dict[str, torch.Tensor]:
    """The actor's weights as the loss (and so `last.pt`) holds them, keyed like the actor's state dict."""
    prefix = "actor_network_params."
    return {key[len(prefix) :]: value.clone() for key, value in loss.state_dict().items() if key.startswith(prefix)}


def _actor_step(loss, optimizer) -> None:
    observation = torch.randn(32, 7)
    action = loss.actor_network(TensorDict({"observation": observation}, batch_size=[32]))
    key = "loc" if "loc" in action else "action"
    optimizer.zero_grad()
    (action[key] - 0.5).square().mean().backward()
    optimizer.step()


def _assert_follows_by_tau(averaged: AveragedActor, loss, optimizer, steps: int = 3) -> None:
    trained = _trained_weights(loss)
    for _ in range(steps):
        before = {key: value.clone() for key, value in averaged.module.state_dict().items()}
        previous = trained
        _actor_step(loss, optimizer)
        trained = _trained_weights(loss)
        assert any(not torch.equal(trained[key], previous[key]) for key in trained), "the optimizer moved the actor"
        averaged.step()
        for key, value in averaged.module.state_dict().items():
            torch.testing.assert_close(value, before[key] + averaged.tau * (trained[key] - before[key]))


@pytest.mark.parametrize("algo_name", ["td3", "ddpg", "sac"])
def test_the_average_follows_each_actor_update_by_tau(algo_name):
    torch.manual_seed(0)
    actor, loss, optimizer = _loss(algo_name)
    averaged = AveragedActor(actor, 0.1)
    assert averaged.module is not actor
    _assert_follows_by_tau(averaged, loss, optimizer)


def test_the_average_keeps_following_after_a_checkpoint_is_loaded():
    # As in a resumed run: the loss (trained actor) is loaded before the average is made.
    torch.manual_seed(0)
    _, saved_loss, saved_optimizer = _loss("td3")
    _actor_step(saved_loss, saved_optimizer)
    actor, loss, optimizer = _loss("td3")
    loss.load_state_dict(saved_loss.state_dict())
    averaged = AveragedActor(actor, 0.1)
    for key, value in averaged.module.state_dict().items():
        torch.testing.assert_close(value, _trained_weights(saved_loss)[key], rtol=0, atol=0)
    _assert_follows_by_tau(averaged, loss, optimizer)


def test_tau_one_is_the_trained_actor_itself():
    torch.manual_seed(0)
    actor, loss, optimizer = _loss("td3")
    averaged = AveragedActor(actor, 1.0)
    _actor_step(loss, optimizer)
    averaged.step()
    for key, value in averaged.module.state_dict().items():
        torch.testing.assert_close(value, _trained_weights(loss)[key], rtol=0, atol=0)


@pytest.mark.parametrize("tau", ["0", "1.5", "-0.1"])
def test_a_tau_outside_zero_one_is_refused_with_its_key(tau):
    cfg = compose_config([f"algo.actor_average_tau={tau}"])
    with pytest.raises(ConfigError, match="algo: actor_average_tau"):
        build_dataclass(AlgoConfig, cfg.algo, "algo")
