"""K TD3 agents updated as one (`train.vectorized_seeds`): their states stacked on a leading agent dimension,
the gradient of rip-train's own loss (TorchRL's modules through `rl/learner.functional_objective`) vmapped
over the agents and compiled with the clipping, both Adam steps, the target networks' soft update and the
averaged actor.

The stack is built from K `Learner`s (their networks, targets, averages and Adam states, copied), steps in
their place, and `copy_to(k, learner)` writes agent k back into its learner, which then collects,
evaluates and checkpoints as in a single-seed run. `matches_learners` is the specification: without the
noise of the target policy and of the spatial smoothness penalty (a vmap draws it per agent), the stacked
update is the maths of K separate learners to float tolerance (tests/rl/test_stacked.py).
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torch.optim.adam import adam

from rip_torchrl.rl.agents import actor_parameters, critic_loss_keys, critic_parameters, make_critic_loss
from rip_torchrl.rl.learner import Learner, _loss_terms, actor_penalties, create_adam_state, functional_objective

Key = tuple[str, ...]


def _parameters_by_key(learner: Learner) -> dict[Key, torch.nn.Parameter]:
    return {tuple(name.split(".")): p for name, p in learner.loss.named_parameters()}


class _StackedAdam:
    """`torch.optim.Adam` of one optimizer of every agent at once, on the stacked tensors: elementwise, so
    each agent's slice steps as its own Adam would. The moments start as the learners' (created as Adam's first
    step would, where a learner never stepped), the hyperparameters are theirs; the agents step together, so
    one step count serves them all."""

    def __init__(self, stacked: TensorDictBase, keys: list[Key], optimizers: list[torch.optim.Adam],
                 learners: list[Learner]) -> None:  # fmt: skip
        self.keys = keys
        self.parameters = [stacked.get(key) for key in keys]
        (self.group,) = optimizers[0].param_groups
        states = [self._states(optimizer, learner) for optimizer, learner in zip(optimizers, learners, strict=True)]
        self.first_moments = [torch.stack([s[i]["exp_avg"] for s in states]).contiguous() for i in range(len(keys))]
        self.second_moments = [torch.stack([s[i]["exp_avg_sq"] for s in states]).contiguous() for i in range(len(keys))]
        counts = {float(s[i]["step"]) for s in states for i in range(len(keys))}
        if len(counts) != 1:
            raise ValueError(f"the agents' Adam step counts differ ({sorted(counts)}): they cannot step as one")
        self.steps = [states[0][i]["step"].clone() for i in range(len(keys))]

    def _states(self, optimizer: torch.optim.Adam, learner: Learner) -> list[dict[str, Tensor]]:
        """`optimizer`'s state of each of `keys`, in their order."""
        create_adam_state(optimizer)
        by_key = _parameters_by_key(learner)
        return [optimizer.state[by_key[key]] for key in self.keys]

    def step(self, gradients: list[Tensor]) -> None:
        group = self.group
        beta1, beta2 = group["betas"]
        with torch.no_grad():
            adam(self.parameters, gradients, self.first_moments, self.second_moments, [], self.steps, foreach=None,
                 capturable=False, differentiable=False, fused=None, decoupled_weight_decay=False, amsgrad=False,
                 beta1=beta1, beta2=beta2, lr=group["lr"], weight_decay=group["weight_decay"], eps=group["eps"],
                 maximize=False)  # fmt: skip

    def copy_to(self, index: int, optimizer: torch.optim.Adam, learner: Learner) -> None:
        """Agent `index`'s moments and step count into `optimizer` (one of `learner`'s), which then saves and
        resumes as if it had taken the steps itself."""
        states = self._states(optimizer, learner)
        for state, first, second, count in zip(states, self.first_moments, self.second_moments, self.steps,
                                               strict=True):  # fmt: skip
            state["step"].copy_(count)
            state["exp_avg"].copy_(first[index])
            state["exp_avg_sq"].copy_(second[index])


class StackedTD3:
    """The learners' parameters, targets, averaged actors and Adam states stacked on a leading agent dimension
    (copies: the learners are left as they were until `copy_to`); `update(samples, index)` steps all of them."""

    def __init__(self, learners: list[Learner], compile_update: bool = True) -> None:
        first = learners[0]
        algo, optim = first.settings.algo, first.settings.optim
        if algo.name != "td3" or first.anchor is not None:
            raise ValueError(f"algo.name = {algo.name}: stacked agents are TD3 agents without an anchor")
        self.agents, self.policy_delay, self.grad_clip = len(learners), algo.policy_delay, optim.grad_clip
        self.tau, self.average_tau = algo.tau, algo.actor_average_tau
        template = copy.deepcopy(first.loss)  # the structure the stacked tensors are swapped into
        key_of = {id(p): key for key, p in _parameters_by_key(first).items()}
        self.critic_keys = [key_of[id(p)] for p in critic_parameters(algo, first.loss)]
        self.actor_keys = [key_of[id(p)] for p in actor_parameters(first.loss)]
        self.names = list(_parameters_by_key(first))
        states = [TensorDict.from_module(learner.loss, as_module=False) for learner in learners]
        stacked = torch.stack(states).contiguous().detach()
        self.weights, self.fixed = stacked.select(*self.names), stacked.exclude(*self.names)
        self.averaged = torch.stack(
            [TensorDict.from_module(learner.averaged_actor.module, as_module=False) for learner in learners]
        ).contiguous().detach()  # fmt: skip
        penalties = actor_penalties(algo, template.actor_network.module, None)
        terms = _loss_terms(template, make_critic_loss(algo, template), critic_loss_keys(algo), penalties)
        gradient = torch.func.grad(functional_objective(template, terms), has_aux=True)
        self._gradient = torch.func.vmap(gradient, in_dims=(0, 0, 0, None), randomness="different")
        self._critic_adam = _StackedAdam(self.weights, self.critic_keys,
                                         [learner.critic_optimizer for learner in learners], learners)  # fmt: skip
        self._actor_adam = _StackedAdam(self.weights, self.actor_keys,
                                        [learner.actor_optimizer for learner in learners], learners)  # fmt: skip
        self._average_template = copy.deepcopy(first.averaged_actor.module)  # the averaged actors' structure
        self._averaged_actions = torch.vmap(self._averaged_action)
        # As Learner's compiled update: the modules keep their structure, so their guards are skipped.
        options = {"guard_filter_fn": torch.compiler.skip_guard_on_all_nn_modules_unsafe}
        self._step_fn = torch.compile(self._step, options=options) if compile_update else self._step

    def _clipped(self, gradients: list[Tensor]) -> list[Tensor]:
        """clip_grad_norm_ per agent: each agent's total norm over its own gradients."""
        norms = torch.stack([g.reshape(self.agents, -1).square().sum(1) for g in gradients]).sum(0).sqrt()
        coefficient = torch.clamp(self.grad_clip / (norms + 1e-6), max=1.0)
        return [g * coefficient.reshape(self.agents, *([1] * (g.dim() - 1))) for g in gradients]

    def _step(self, samples: TensorDictBase, update_actor: bool) -> dict[str, Tensor]:
        gradients, logged = self._gradient(self.weights, self.fixed, samples, update_actor)
        self._critic_adam.step(self._clipped([gradients.get(key) for key in self.critic_keys]))
        if update_actor:
            self._actor_adam.step(self._clipped([gradients.get(key) for key in self.actor_keys]))
            with torch.no_grad():  # TD3's soft target update (eq. 14) and the averaged actor, every agent
                for name in ("actor_network_params", "qvalue_network_params"):
                    for key, target in self.fixed[f"target_{name}"].items(True, True):
                        target.lerp_(self.weights[name].get(key), self.tau)
                for key, average in self.averaged.items(True, True):
                    average.lerp_(self.weights["actor_network_params"].get(key), self.average_tau)
        return logged

    def _averaged_action(self, weights: TensorDictBase, observation: Tensor) -> Tensor:
        with weights.to_module(self._average_template):
            inputs = TensorDict({"observation": observation}, batch_size=observation.shape[:-1])
            return self._average_template(inputs)["action"]

    @torch.no_grad()
    def averaged_actions(self, observation: Tensor) -> Tensor:
        """Every agent's averaged actor (the one a run evaluates and saves), agent k on `observation[k]`:
        [K, n, observation] -> actions [K, n, 1]."""
        return self._averaged_actions(self.averaged, observation)

    def update(self, samples: TensorDictBase, update_index: int) -> dict[str, Tensor]:
        """Gradient step `update_index` (from 1) of every agent, agent k on `samples[k]`; the logged loss
        terms, one value per agent."""
        return self._step_fn(samples, update_index % self.policy_delay == 0)

    @torch.no_grad()
    def copy_to(self, index: int, learner: Learner) -> None:
        """Agent `index` into `learner`: its networks, targets, averaged actor and both Adam states."""
        own = TensorDict.from_module(learner.loss, as_module=False)
        own.update_(self.weights[index])
        own.update_(self.fixed[index])
        TensorDict.from_module(learner.averaged_actor.module, as_module=False).update_(self.averaged[index])
        self._critic_adam.copy_to(index, learner.critic_optimizer, learner)
        self._actor_adam.copy_to(index, learner.actor_optimizer, learner)


def matches_learners(stacked: StackedTD3, learners: list[Learner], samples: list[TensorDictBase],
                     copies: list[Learner]) -> float:  # fmt: skip
    """The largest difference, over every agent's parameters, targets, averaged actor and Adam moments,
    between the `learners` (eager, updated one by one on each stack of `samples`) and `copies` (learners
    built as they were, never stepped) into which `stacked` copied its agents after the same updates."""
    for index, batch in enumerate(samples, start=1):
        stacked.update(batch, index)
        for agent, learner in enumerate(learners):
            learner.update(batch[agent], index, frames=10**9)
    difference = 0.0
    for agent, (learner, ours) in enumerate(zip(learners, copies, strict=True)):
        stacked.copy_to(agent, ours)
        pairs = []
        for a, b in ((ours.loss, learner.loss), (ours.averaged_actor.module, learner.averaged_actor.module)):
            pairs += list(zip(TensorDict.from_module(a).values(True, True),
                              TensorDict.from_module(b).values(True, True), strict=True))  # fmt: skip
        for optimizer in ("actor_optimizer", "critic_optimizer"):
            mine, theirs = (getattr(x, optimizer).state_dict()["state"] for x in (ours, learner))
            pairs += [(mine[i][name], theirs[i][name]) for i in theirs for name in ("exp_avg", "exp_avg_sq", "step")]
        difference = max(difference, *((a - b).abs().max().item() for a, b in pairs if a.is_floating_point()))
    return difference
