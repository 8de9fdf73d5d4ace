"""K TD3 agents updated as one: their states stacked, the gradient of rip-train's own loss (TorchRL's modules
through `rl/learner.functional_objective`) vmapped over the agents and compiled with the clipping, both Adam
steps, the target networks' soft update and the averaged actor (issue 22, many seeds in one process).

The update that many seeds in one process would run, measured before any such option exists in rip-train:
`python benchmarks/bench_train.py stacked` times it against one agent's `Learner.update`. `matches_learners`
checks it against K separate eager learners first: without the noise of the target policy and of the
spatial smoothness penalty (a vmap draws it per agent), the same maths to float tolerance.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torch.optim.adam import adam

from rip_torchrl.rl.agents import actor_parameters, critic_loss_keys, critic_parameters, make_critic_loss
from rip_torchrl.rl.learner import Learner, _loss_terms, actor_penalties, functional_objective


class StackedTD3:
    """The learners' parameters, targets, averaged actors and Adam states stacked on a leading agent dimension
    (copies: the learners themselves are left as they were); `update(samples, index)` steps all of them."""

    def __init__(self, learners: list[Learner], compile_update: bool = True) -> None:
        first = learners[0]
        algo, optim = first.settings.algo, first.settings.optim
        self.agents, self.policy_delay, self.grad_clip = len(learners), algo.policy_delay, optim.grad_clip
        self.tau, self.average_tau = algo.tau, algo.actor_average_tau
        template = copy.deepcopy(first.loss)  # the structure the stacked tensors are swapped into
        key_of = {id(p): tuple(name.split(".")) for name, p in first.loss.named_parameters()}
        self.critic_keys = [key_of[id(p)] for p in critic_parameters(algo, first.loss)]
        self.actor_keys = [key_of[id(p)] for p in actor_parameters(first.loss)]
        names = [tuple(name.split(".")) for name, _ in first.loss.named_parameters()]
        states = [TensorDict.from_module(learner.loss, as_module=False) for learner in learners]
        stacked = torch.stack(states).contiguous().detach()
        self.weights, self.fixed = stacked.select(*names), stacked.exclude(*names)
        self.averaged = torch.stack(
            [TensorDict.from_module(learner.averaged_actor.module, as_module=False) for learner in learners]
        ).contiguous().detach()  # fmt: skip
        penalties = actor_penalties(algo, template.actor_network.module, None)
        terms = _loss_terms(template, make_critic_loss(algo, template), critic_loss_keys(algo), penalties)
        gradient = torch.func.grad(functional_objective(template, terms), has_aux=True)
        self._gradient = torch.func.vmap(gradient, in_dims=(0, 0, 0, None), randomness="different")
        self._critic_adam = self._adam(self.critic_keys, optim.critic_lr)
        self._actor_adam = self._adam(self.actor_keys, optim.actor_lr)
        # As Learner's compiled update: the modules keep their structure, so their guards are skipped.
        options = {"guard_filter_fn": torch.compiler.skip_guard_on_all_nn_modules_unsafe}
        self._step_fn = torch.compile(self._step, options=options) if compile_update else self._step

    def _adam(self, keys: list[tuple[str, ...]], lr: float):
        """Adam on the stacked tensors: elementwise, so each agent's slice steps as its own Adam would (the
        agents step together, so one step count serves them all)."""
        parameters = [self.weights.get(key) for key in keys]
        first_moments = [torch.zeros_like(p) for p in parameters]
        second_moments = [torch.zeros_like(p) for p in parameters]
        steps = [torch.tensor(0.0) for _ in parameters]

        def step(gradients: list[Tensor]) -> None:
            with torch.no_grad():
                adam(parameters, gradients, first_moments, second_moments, [], steps, foreach=None,
                     capturable=False, differentiable=False, fused=None, decoupled_weight_decay=False,
                     amsgrad=False, beta1=0.9, beta2=0.999, lr=lr, weight_decay=0.0, eps=1e-8,
                     maximize=False)  # fmt: skip

        return step

    def _clipped(self, gradients: list[Tensor]) -> list[Tensor]:
        """clip_grad_norm_ per agent: each agent's total norm over its own gradients."""
        norms = torch.stack([g.reshape(self.agents, -1).square().sum(1) for g in gradients]).sum(0).sqrt()
        coefficient = torch.clamp(self.grad_clip / (norms + 1e-6), max=1.0)
        return [g * coefficient.reshape(self.agents, *([1] * (g.dim() - 1))) for g in gradients]

    def _step(self, samples: TensorDictBase, update_actor: bool) -> dict[str, Tensor]:
        gradients, logged = self._gradient(self.weights, self.fixed, samples, update_actor)
        self._critic_adam(self._clipped([gradients.get(key) for key in self.critic_keys]))
        if update_actor:
            self._actor_adam(self._clipped([gradients.get(key) for key in self.actor_keys]))
            with torch.no_grad():  # TD3's soft target update (eq. 14) and the averaged actor, every agent
                for name in ("actor_network_params", "qvalue_network_params"):
                    for key, target in self.fixed[f"target_{name}"].items(True, True):
                        target.lerp_(self.weights[name].get(key), self.tau)
                for key, average in self.averaged.items(True, True):
                    average.lerp_(self.weights["actor_network_params"].get(key), self.average_tau)
        return logged

    def update(self, samples: TensorDictBase, update_index: int) -> dict[str, Tensor]:
        """Gradient step `update_index` (from 1) of every agent, agent k on `samples[k]`."""
        return self._step_fn(samples, update_index % self.policy_delay == 0)

    def agent(self, index: int) -> dict[str, TensorDictBase]:
        """Agent `index`'s parameters, the rest of its loss state, and its averaged actor."""
        return {"weights": self.weights[index], "fixed": self.fixed[index], "averaged": self.averaged[index]}


def matches_learners(stacked: StackedTD3, learners: list[Learner], samples: list[TensorDictBase]) -> float:
    """The largest difference, over every agent's parameters, targets and averaged actor, between `stacked`
    and the `learners` (eager, updated one by one) after an update on each stack of `samples`."""
    for index, batch in enumerate(samples, start=1):
        stacked.update(batch, index)
        for agent, learner in enumerate(learners):
            learner.update(batch[agent], index, frames=10**9)
    difference = 0.0
    for agent, learner in enumerate(learners):
        state = stacked.agent(agent)
        own = TensorDict.from_module(learner.loss, as_module=False)
        ours = state["weights"].update(state["fixed"])
        pairs = [(ours.get(key), own.get(key)) for key in ours.keys(True, True)]
        pairs += list(zip(state["averaged"].values(True, True),
                          TensorDict.from_module(learner.averaged_actor.module, as_module=False).values(True, True),
                          strict=True))  # fmt: skip
        difference = max(difference, *((a - b).abs().max().item() for a, b in pairs if a.is_floating_point()))
    return difference
