"""K TD3 agents stacked into one update (`train.vectorized_seeds`) take the steps K separate learners take.

Eager here: compiling the vmapped step takes about two minutes. `make bench-train` (bench_train.py stacked) checks the
compiled stack against separate learners the same way before it times it, and fails above 1e-5."""

import dataclasses

import pytest
import torch
from tensordict import TensorDict

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.rl.agents import UPRIGHT_AT_REST
from rip_torchrl.rl.learner import make_learner
from rip_torchrl.rl.settings import Settings
from rip_torchrl.rl.stacked import StackedTD3, matches_learners
from rip_torchrl.train import evaluate, evaluate_stacked, make_training_env, transition_keys

# Without noise draws (a vmap draws them per agent, a learner from the global stream) the maths is the same.
NOISELESS = ["algo.policy_noise=0.0", "algo.smoothness_spatial_weight=0.0", "algo.smoothness_temporal_weight=0.1"]


def _learners(agents: int, *overrides: str):
    cfg = compose_config([*NOISELESS, *overrides])
    settings = Settings.from_config(cfg)
    settings = dataclasses.replace(settings, train=dataclasses.replace(settings.train, compile_update=False))
    env = make_training_env(cfg, num_envs=4, seed=0)
    learners = []
    for agent in range(agents):
        torch.manual_seed(agent)
        learners.append(make_learner(settings, env.action_spec_unbatched))
    with torch.no_grad():
        transitions = env.rollout(64, break_when_any_done=False).reshape(-1).select(*transition_keys(settings.algo))
    generator = torch.Generator().manual_seed(0)
    stacks = [torch.stack([transitions[torch.randperm(256, generator=generator)[:128]] for _ in range(agents)])
              for _ in range(6)]  # fmt: skip
    return learners, stacks


def _first_actor_weight(learner) -> torch.Tensor:
    return next(learner.actor.parameters())


def test_stacked_agents_take_the_steps_of_separate_learners_and_copy_back_every_piece_of_their_state():
    learners, stacks = _learners(3)
    # different initial networks, different mini-batches: a mix-up of agents would show
    assert not torch.equal(_first_actor_weight(learners[0]), _first_actor_weight(learners[1]))
    copies, _ = _learners(3)
    difference = matches_learners(StackedTD3(learners, compile_update=False), learners, stacks, copies)
    assert difference < 1e-5


def test_a_stack_continues_each_learners_adam_state():
    learners, stacks = _learners(2)
    for index, stack in enumerate(stacks[:2], start=1):  # the learners step on their own first
        for agent, learner in enumerate(learners):
            learner.update(stack[agent], index, frames=10**9)
    stacked = StackedTD3(learners, compile_update=False)
    first = next(iter(learners[1].critic_optimizer.state.values()))["exp_avg"]
    assert torch.equal(stacked._critic_adam.first_moments[0][1], first) and first.abs().sum() > 0
    copy = TensorDict.from_module(learners[1].loss).clone()
    stacked.copy_to(1, learners[1])  # nothing stepped since: the same state comes back
    assert (TensorDict.from_module(learners[1].loss) == copy).all()


def test_only_td3_agents_without_an_anchor_stack():
    learners, _ = _learners(1, "algo=ddpg")
    with pytest.raises(ValueError, match=r"algo\.name = ddpg: stacked agents are TD3 agents without an anchor"):
        StackedTD3(learners)


def test_one_stacked_evaluation_gives_each_agent_its_own_evaluation():
    """Every agent's averaged actor on its own seed's resets in one rollout of K blocks: per agent the return
    and success rate `evaluate` gives that agent's learner alone (float rounding of a vmapped matmul aside)."""
    learners, stacks = _learners(3)
    stacked = StackedTD3(learners, compile_update=False)
    for index, stack in enumerate(stacks[:2], start=1):
        stacked.update(stack, index)
    for agent, learner in enumerate(learners):
        stacked.copy_to(agent, learner)
    cfg = compose_config(["env=sim2real", "env.sensors.angle_noise_std=0.001", "env.episode_time=1.0"])
    seeds = [10_003, 10_004, 10_005]
    together = evaluate_stacked(make_env(cfg, batch_size=(3 * 4,)), stacked, seeds)
    alone = [evaluate(make_env(cfg, batch_size=(4,)), learner.averaged_actor.module, seed)
             for learner, seed in zip(learners, seeds, strict=True)]  # fmt: skip
    assert len({round(eval_return, 3) for eval_return, _ in alone}) == 3  # a mix-up of agents or seeds would show
    for (ours, our_success), (theirs, their_success) in zip(together, alone, strict=True):
        assert ours == pytest.approx(theirs, rel=1e-5) and our_success == their_success


def test_stacked_agents_with_the_goal_shifted_actor_take_the_steps_of_separate_learners():
    """The goal pass runs in each vmapped agent as in a learner alone. Its gradients are differences of nearly
    equal sums (a weight that moves trunk(obs) and trunk(goal) alike), whose rounding differs between a vmapped
    and a lone matrix product, and Adam's first steps normalize such near-zero components to a fraction of a
    step: the two paths agree within one step at lr 1e-3 (2.3e-4 on these mini-batches, 8e-6 on others),
    where a mix-up of agents or a lost goal shift differs by the trunk's output at the goal (> 1e-2)."""
    learners, stacks = _learners(2, "algo.actor_zero_at_upright=true")
    goal = torch.tensor([UPRIGHT_AT_REST])
    assert all(learner.actor.module[0].trunk(goal).abs().item() > 1e-2 for learner in learners)
    copies, _ = _learners(2, "algo.actor_zero_at_upright=true")
    assert matches_learners(StackedTD3(learners, compile_update=False), learners, stacks, copies) < 1e-3
