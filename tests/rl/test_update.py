"""The gradient step (critics, actor, smoothness penalty): compiled (torch.func.grad of the TorchRL losses in one
graph) and eager (their backward()) compute the same updates, for td3, ddpg and sac."""

import copy
import dataclasses

import pytest
import torch
import torch._inductor.config

from rip_torchrl.config import compose_config
from rip_torchrl.rl import agents
from rip_torchrl.rl.learner import Learner, make_learner
from rip_torchrl.rl.settings import Settings
from rip_torchrl.train import make_training_env, transition_keys


def _learner(settings: Settings, action_spec, compile_update: bool, seed: int = 0) -> Learner:
    torch.manual_seed(seed)
    train = dataclasses.replace(settings.train, compile_update=compile_update)
    return make_learner(dataclasses.replace(settings, train=train), action_spec)


def _seeded(learner: Learner, batch, step: int):
    """Update number step + 1: the actor steps on odd `step`s (policy_delay 2)."""
    torch.manual_seed(step)
    return learner.update(batch, step + 1, frames=0)


def _setup(*overrides: str):
    cfg = compose_config(["algo.smoothness_spatial_weight=1.0", "algo.smoothness_temporal_weight=0.1",
                          "algo.smoothness_observation_std=[0.01,0.01,0.3,0.01,0.01,0.3,0.0]", *overrides])  # fmt: skip
    settings = Settings.from_config(cfg)
    env = make_training_env(cfg, num_envs=4, seed=0)
    with torch.no_grad():
        transitions = env.rollout(64, break_when_any_done=False).reshape(-1).select(*transition_keys(settings.algo))
    batches = [transitions[torch.randperm(transitions.numel(), generator=torch.Generator().manual_seed(i))[:128]]
               for i in range(6)]  # fmt: skip
    return settings, env.action_spec_unbatched, batches


def _max_actor_difference(first, second) -> float:
    pairs = zip(first.actor_network_params.values(True, True), second.actor_network_params.values(True, True),
                strict=True)  # fmt: skip
    return max((p - q).abs().max().item() for p, q in pairs)


NO_SMOOTHNESS = ("algo.smoothness_spatial_weight=0.0", "algo.smoothness_temporal_weight=0.0")  # for sac's actor
ALGORITHMS = {"td3": (), "ddpg": (), "sac": NO_SMOOTHNESS}


# The compiled step is torch.func.grad of the loss modules, the eager one their backward(): the same TorchRL
# maths in two forms. TD3's target policy smoothing and SAC's actor draw noise; inductor has its own RNG
# unless it falls back to eager's.
@torch._inductor.config.patch(fallback_random=True)
@pytest.mark.parametrize("algo", ALGORITHMS)
def test_compiled_update_matches_eager(algo):
    settings, action_spec, batches = _setup(f"algo={algo}", *ALGORITHMS[algo])
    eager, compiled = (_learner(settings, action_spec, compile_update) for compile_update in (False, True))
    delay = settings.algo.policy_delay
    for step, batch in enumerate(batches):
        eager_losses, compiled_losses = (_seeded(learner, copy.deepcopy(batch), step) for learner in (eager, compiled))
        if algo != "sac":
            assert ("loss_smoothness" in eager_losses) == ((step + 1) % delay == 0), "the penalty rides with the actor"
        for key in eager_losses:
            torch.testing.assert_close(compiled_losses[key], eager_losses[key], rtol=1e-4, atol=1e-5,
                                       msg=f"{algo} step {step}: {key}")  # fmt: skip
    moved = _max_actor_difference(eager.loss, compiled.loss)
    assert moved < 1e-5, f"{algo}: actor parameters differ by {moved} after 6 steps"
    critics = max((p - q).abs().max().item() for p, q in zip(agents.critic_parameters(settings.algo, eager.loss),
                  agents.critic_parameters(settings.algo, compiled.loss), strict=True))  # fmt: skip
    assert critics < 1e-5, f"{algo}: critic parameters differ by {critics} after 6 steps"
    # The compiled step runs Adam inside the graph; its state (step counts, moments) is what a checkpoint saves.
    pairs = ((eager.actor_optimizer, compiled.actor_optimizer), (eager.critic_optimizer, compiled.critic_optimizer))
    for name, (eager_optimizer, compiled_optimizer) in zip(("actor", "critic"), pairs, strict=True):
        eager_state, compiled_state = eager_optimizer.state_dict()["state"], compiled_optimizer.state_dict()["state"]
        assert eager_state.keys() == compiled_state.keys(), f"{name} optimizer: state for different parameters"
        for index, state in eager_state.items():
            for key, value in state.items():
                torch.testing.assert_close(compiled_state[index][key], value, rtol=1e-4, atol=1e-6,
                                           msg=f"{algo} {name} optimizer parameter {index}: {key}")  # fmt: skip
    actor_steps = eager.actor_optimizer.state_dict()["state"][0]["step"].item()
    assert actor_steps == len(batches) // delay, f"{algo}: {actor_steps} actor steps in {len(batches)} updates"


@torch._inductor.config.patch(fallback_random=True)
def test_a_second_compiled_update_in_the_process_steps_its_own_networks():
    """The compiled step skips the guards on nn modules; a second learner must still not reuse the first's."""
    settings, action_spec, batches = _setup()
    first = _learner(settings, action_spec, compile_update=True, seed=0)
    for step, batch in enumerate(batches[:2]):
        _seeded(first, copy.deepcopy(batch), step)
    first_before = copy.deepcopy(first.loss.actor_network_params)
    eager, compiled = (_learner(settings, action_spec, compile_update, seed=1) for compile_update in (False, True))
    for step, batch in enumerate(batches):
        eager_losses, compiled_losses = (_seeded(learner, copy.deepcopy(batch), step) for learner in (eager, compiled))
        for key in eager_losses:
            torch.testing.assert_close(compiled_losses[key], eager_losses[key], rtol=1e-4, atol=1e-5,
                                       msg=f"step {step}: {key}")  # fmt: skip
    assert _max_actor_difference(eager.loss, compiled.loss) < 1e-5
    untouched = max((p - q).abs().max().item() for p, q in zip(first_before.values(True, True),
                    first.loss.actor_network_params.values(True, True), strict=True))  # fmt: skip
    assert untouched == 0.0, "the second learner's steps moved the first learner's actor"


@pytest.mark.parametrize("algo", ["td3", "ddpg", "sac"])
def test_the_critic_only_loss_is_the_full_losss_critic_terms(algo):
    """Between delayed actor updates only the critics' terms are computed; they must be the full loss's."""
    settings, action_spec, batches = _setup(f"algo={algo}")
    actor, critic = agents.make_actor(settings.algo, action_spec), agents.make_critic(settings.algo)
    loss, _ = agents.make_loss(settings.algo, actor, critic, action_spec)
    critic_loss = agents.make_critic_loss(settings.algo, loss)
    for step, batch in enumerate(batches[:3]):
        torch.manual_seed(step)
        full = loss(copy.deepcopy(batch))
        torch.manual_seed(step)
        alone = critic_loss(copy.deepcopy(batch))
        assert set(alone) == set(agents.critic_loss_keys(settings.algo))
        for key, value in alone.items():
            torch.testing.assert_close(value, full[key], rtol=0, atol=0, msg=f"{algo} step {step}: {key}")


def test_a_compiled_sac_update_leaves_a_loss_that_checkpoints():
    """SACLoss creates its target-entropy buffer lazily; created inside the compiled step it was lost."""
    settings, action_spec, batches = _setup("algo=sac", *NO_SMOOTHNESS)
    learner = _learner(settings, action_spec, compile_update=True)
    for step, batch in enumerate(batches[:2]):
        learner.update(copy.deepcopy(batch), step + 1, frames=0)  # SAC steps the actor every time (policy_delay 1)
        state = learner.loss.state_dict()
        assert "_target_entropy" in state, f"step {step}: the target entropy is missing from the checkpoint"
