"""The learner: everything that learns from replayed transitions, in one object.

`make_learner(settings, action_spec)` builds the actor, the critics, the TorchRL loss with its target
networks, the two Adam optimizers, the (compiled) gradient step and the averaged actor. `Learner.update`
takes one mini-batch: a critic step, and every `algo.policy_delay` updates an actor step followed by the
soft target update and the averaged actor. `actor_state` / `agent_state` / `load_agent_state` are the one
writer and reader of what a checkpoint holds of it (`rl/checkpoint.py` writes the files).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torch.optim.adam import adam
from torch.optim.optimizer import _get_scalar_dtype
from torchrl.data import TensorSpec

from rip_torchrl.rl import fine_tune
from rip_torchrl.rl.agents import (
    AlgoConfig,
    actor_parameters,
    critic_loss_keys,
    critic_parameters,
    make_actor,
    make_critic,
    make_critic_loss,
    make_loss,
)
from rip_torchrl.rl.averaging import AveragedActor
from rip_torchrl.rl.checkpoint import actor_file_state
from rip_torchrl.rl.settings import Settings
from rip_torchrl.rl.smoothness import make_smoothness_penalty


class Learner:
    """The networks, their optimizers and the update of one TD3 / DDPG / SAC agent (`make_learner`)."""

    def __init__(self, settings: Settings, action_spec: TensorSpec, initial_actor: dict | None = None,
                 initial_path: Path | None = None) -> None:  # fmt: skip
        algo, optim = settings.algo, settings.optim
        self.settings = settings
        self.actor = make_actor(algo, action_spec)
        if initial_actor is not None:  # before the loss copies the actor into its target
            fine_tune.load_into(self.actor, initial_actor, "actor", initial_path)
        self.loss, self.target_updater = make_loss(algo, self.actor, make_critic(algo), action_spec)
        self.actor_optimizer = torch.optim.Adam(actor_parameters(self.loss), lr=optim.actor_lr)
        self.critic_optimizer = torch.optim.Adam(critic_parameters(algo, self.loss), lr=optim.critic_lr)
        self.averaged_actor = AveragedActor(self.actor, algo.actor_average_tau)
        # algo.anchor_weight: a frozen copy of the starting actor (the init_from agent's averaged actor,
        # loaded by make_learner; a resume restores it from last.pt)
        self.anchor = copy.deepcopy(self.actor).requires_grad_(False) if algo.anchor_weight else None
        self._gradient_step = make_update(
            self.loss, self.actor_optimizer, self.critic_optimizer, critic_loss_keys(algo), optim.grad_clip,
            settings.train.compile_update, actor_penalties(algo, self.actor.module, self.anchor),
            critic_loss=make_critic_loss(algo, self.loss),
        )  # fmt: skip

    def update(self, sample: TensorDictBase, update_index: int, frames: int) -> dict[str, Tensor]:
        """Gradient step number `update_index` (from 1, over the whole run) on `sample`, `frames` into the
        run: the critics always, the actor every `algo.policy_delay` steps (not before
        `train.actor_hold_frames`), then the targets and the average. Returns the loss terms, detached."""
        update_actor = (
            update_index % self.settings.algo.policy_delay == 0 and frames >= self.settings.train.actor_hold_frames
        )
        losses = self._gradient_step(sample, update_actor)
        if update_actor:
            self.target_updater.step()
            self.averaged_actor.step()
        return losses

    # The files a run writes nest: actor.pt / best.pt (the averaged actor) in agent.pt (and the critics,
    # targets and optimizers) in last.pt (and the buffer, counters and RNG a resume continues from).
    def actor_state(self, frames: int) -> dict[str, Any]:
        return actor_file_state(self.averaged_actor.module.state_dict(), self.settings.algo, frames)

    def agent_state(self, frames: int) -> dict[str, Any]:
        anchor = {} if self.anchor is None else {"anchor": self.anchor.state_dict()}
        return {**self.actor_state(frames), "loss": self.loss.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(), **anchor}  # fmt: skip

    def load_agent_state(self, state: dict[str, Any], fine_tuning_from: Path | None = None) -> None:
        """Continue from an `agent_state` (or a last.pt). From another run (`fine_tuning_from`, init_from)
        the trained actor restarts at that run's averaged actor; a resume restores it exactly."""
        if fine_tuning_from is None:
            self.loss.load_state_dict(state["loss"])
            if self.anchor is not None:
                self.anchor.load_state_dict(state["anchor"])
        else:
            fine_tune.load_into(self.loss, fine_tune.from_averaged_actor(state), "agent", fine_tuning_from)
            if self.anchor is not None:
                self.anchor.load_state_dict(state["actor"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.load_average(state.get("actor"))

    def load_average(self, saved: dict[str, Tensor] | None) -> None:
        """Restart the average at the trained actor, then restore `saved` if given (an older checkpoint
        without one keeps the trained actor)."""
        self.averaged_actor = AveragedActor(self.actor, self.settings.algo.actor_average_tau)
        if saved is not None:
            self.averaged_actor.load_state_dict(saved)


def make_learner(settings: Settings, action_spec: TensorSpec, initial: fine_tune.InitialAgent | None = None) -> Learner:
    """A fresh learner, or one that starts from `initial` (init_from: a whole agent, or an actor alone)."""
    if initial is None:
        return Learner(settings, action_spec)
    if not initial.full:  # the average starts at the loaded actor
        return Learner(settings, action_spec, initial.state["actor"], initial.path)
    learner = Learner(settings, action_spec)
    learner.load_agent_state(initial.state, fine_tuning_from=initial.path)
    return learner


ActorPenalty = Callable[[TensorDictBase, Callable[[Tensor], Tensor]], Tensor]


def actor_penalties(algo: AlgoConfig, actor_network: torch.nn.Module, anchor: torch.nn.Module | None,
                    ) -> dict[str, ActorPenalty]:  # fmt: skip
    """The terms added to the actor's loss, by logged name: the smoothness penalties (rl/smoothness.py) and,
    when fine-tuning with `algo.anchor_weight`, the pull toward the starting actor `anchor`."""
    penalties = {}
    smoothness = make_smoothness_penalty(algo, actor_network)
    if smoothness is not None:
        penalties["loss_smoothness"] = smoothness
    if anchor is not None:
        penalties["loss_anchor"] = fine_tune.make_anchor_penalty(anchor.module, algo.anchor_weight)
    return penalties


def make_update(loss, actor_optimizer, critic_optimizer, critic_keys: tuple[str, ...], grad_clip: float,
                compile_update: bool, penalties: dict[str, ActorPenalty] | None = None, *,
                critic_loss: Callable[[TensorDictBase], dict[str, Tensor]],
                ) -> Callable[[TensorDictBase, bool], dict[str, Tensor]]:  # fmt: skip
    """`update(sample, update_actor)`: one critic step, and with `update_actor` one actor step too.

    `loss(sample)` gives every term; `critic_loss(sample)` (`make_critic_loss`) only the
    `critic_keys` terms, which is all a step without the actor needs. Each of `penalties`
    (`actor_penalties`: `penalty(sample, act)`, `act` the actor's network) is added to the actor's loss
    and logged under its name.

    TorchRL's losses detach the critic inside the actor loss and the actor inside the critic target, so
    the gradient of the sum gives each network its own; stepping before the gradient is complete would
    invalidate it. The losses are TorchRL's modules in both forms of the step:
    - eager (`compile_update` false): `backward()` of the summed terms, as TorchRL's examples do;
    - compiled: the networks are tiny, so Python, tensordict and autograd-engine overhead, not arithmetic,
      set the speed. `torch.func.grad` of the same loss modules, run on their parameters swapped in as one
      TensorDict (`TensorDict.to_module`), puts the forward and backward passes, the clipping and both Adam
      steps in one graph under `torch.compile` (a `backward()` splits it into pieces with a cache lookup
      each, and runs the backward through the autograd engine): ~1.5x faster per update (BENCHMARKS.md), the
      same arithmetic (tests/rl/test_update.py compares it with the eager step for td3, ddpg and sac).
    """
    loss_terms = _loss_terms(loss, critic_loss, critic_keys, penalties or {})
    if not compile_update:
        return _eager_update(loss_terms, actor_optimizer, critic_optimizer, grad_clip)
    return _compiled_update(loss, loss_terms, actor_optimizer, critic_optimizer, grad_clip)


LossTerms = Callable[..., dict[str, Tensor]]


def _loss_terms(loss, critic_loss, critic_keys: tuple[str, ...], penalties: dict[str, ActorPenalty]) -> LossTerms:
    """`terms(sample, update_actor, act=None)`: the logged terms; the penalties evaluate the actor as `act`
    if given (else its own network)."""
    actor_network = loss.actor_network.module

    def terms(sample: TensorDictBase, update_actor: bool, act: Callable[[Tensor], Tensor] | None = None):
        if not update_actor:
            return critic_loss(sample)
        values = loss(sample)
        logged = {key: values[key] for key in (*critic_keys, "loss_actor")}
        for name, penalty in penalties.items():
            logged[name] = penalty(sample, actor_network if act is None else act)
        return logged

    return terms


def _parameters(optimizer: torch.optim.Optimizer) -> list[Tensor]:
    return [p for group in optimizer.param_groups for p in group["params"]]


def _eager_update(loss_terms: LossTerms, actor_optimizer, critic_optimizer, grad_clip: float):
    """The step as TorchRL's examples write it: `backward()` of the summed terms, clip, step."""
    critic_params, actor_params = _parameters(critic_optimizer), _parameters(actor_optimizer)

    def eager_update(sample: TensorDictBase, update_actor: bool) -> dict[str, Tensor]:
        logged = loss_terms(sample, update_actor)
        actor_optimizer.zero_grad(set_to_none=True)
        critic_optimizer.zero_grad(set_to_none=True)
        sum(logged.values()).backward()
        torch.nn.utils.clip_grad_norm_(critic_params, grad_clip)
        critic_optimizer.step()
        if update_actor:
            torch.nn.utils.clip_grad_norm_(actor_params, grad_clip)
            actor_optimizer.step()
        return {key: value.detach() for key, value in logged.items()}

    return eager_update


def functional_objective(loss, loss_terms: LossTerms) -> Callable[..., tuple[Tensor, dict[str, Tensor]]]:
    """`objective(weights, fixed, sample, update_actor)`: the summed terms of `loss_terms` (and the terms) with
    `weights` (the loss's parameters) and `fixed` (the rest of its state: target networks, constants)
    swapped into `loss`. A function of its tensors alone, for `torch.func.grad`, and for `torch.func.vmap`
    over agents whose states are stacked (benchmarks/stacked_td3.py)."""
    actor_module = loss.actor_network.module  # the actor's network, which the smoothness penalty evaluates

    def objective(weights: TensorDictBase, fixed: TensorDictBase, sample: TensorDictBase, update_actor: bool):
        # The loss swaps its `actor_network_params` (the weights differentiated) into its actor for its own
        # terms; the penalty, outside the loss, evaluates the actor's network on the same tensors.
        actor_tensors = {".".join(key[1:]): value for key, value in weights["actor_network_params"].items(True, True)}

        def act(observation: Tensor) -> Tensor:
            return torch.func.functional_call(actor_module, actor_tensors, (observation,))

        # update_batch_size: under vmap the stacked states are seen one agent at a time (batch size [])
        with fixed.clone(False).update(weights, update_batch_size=True).to_module(loss):
            logged = loss_terms(sample, update_actor, act)
        return sum(logged.values()), logged

    return objective


def _compiled_update(loss, loss_terms: LossTerms, actor_optimizer, critic_optimizer, grad_clip: float):
    """The same step as one graph: `torch.func.grad` of the loss on its parameters, clipping, both Adams."""
    critic_params, actor_params = _parameters(critic_optimizer), _parameters(actor_optimizer)
    names = [name for name, _ in loss.named_parameters()]
    key_of = {id(parameter): tuple(name.split(".")) for name, parameter in loss.named_parameters()}
    state = TensorDict.from_module(loss, as_module=False)
    # Views of the parameters (their storage: Adam's in-place steps and load_state_dict show through) and
    # the rest of the loss's state (target networks, constants), which the soft update changes in place.
    weights = state.select(*(tuple(name.split(".")) for name in names)).detach()
    fixed = state.exclude(*(tuple(name.split(".")) for name in names))
    step_critics, step_actor = _adam_with_gradients(critic_optimizer), _adam_with_gradients(actor_optimizer)
    objective = functional_objective(loss, loss_terms)
    gradient = torch.func.grad(lambda weights, sample, update_actor: objective(weights, fixed, sample, update_actor),
                               has_aux=True)  # fmt: skip

    def update(sample: TensorDictBase, update_actor: bool) -> dict[str, Tensor]:
        gradients, logged = gradient(weights, sample, update_actor)
        step_critics(_clipped([gradients.get(key_of[id(p)]) for p in critic_params], grad_clip))
        if update_actor:
            step_actor(_clipped([gradients.get(key_of[id(p)]) for p in actor_params], grad_clip))
        return {key: value.detach() for key, value in logged.items()}

    # The loss modules and optimizers keep their structure for the whole run (only tensor values change),
    # so the guards on them are skipped: evaluating them was a fifth of the compiled step's time.
    return torch.compile(update, options={"guard_filter_fn": torch.compiler.skip_guard_on_all_nn_modules_unsafe})


def _clipped(gradients: list[Tensor], max_norm: float) -> list[Tensor]:
    """`clip_grad_norm_`'s arithmetic on a list of gradients: scaled by min(1, max_norm / (norm + 1e-6))."""
    coefficient = torch.clamp(max_norm / (torch.nn.utils.get_total_norm(gradients) + 1e-6), max=1.0)
    return [gradient * coefficient for gradient in gradients]


def create_adam_state(optimizer: torch.optim.Adam) -> None:
    """Each parameter's Adam state (step, moments) as `Adam.step` creates it on its first call, where it has none."""
    for group in optimizer.param_groups:
        for parameter in group["params"]:
            state = optimizer.state[parameter]
            if not state:
                state["step"] = torch.tensor(0.0, dtype=_get_scalar_dtype())
                state["exp_avg"] = torch.zeros_like(parameter, memory_format=torch.preserve_format)
                state["exp_avg_sq"] = torch.zeros_like(parameter, memory_format=torch.preserve_format)


def _adam_with_gradients(optimizer: torch.optim.Adam) -> Callable[[list[Tensor]], None]:
    """`step(gradients)`: `optimizer.step()` with the gradients given in the order of its parameters instead
    of read from `.grad`: the call of `torch.optim.adam.adam` that `Adam.step` makes, on the optimizer's own
    state, which is created here as `Adam.step` creates it on its first call (checkpoints, `load_state_dict`
    and an eager step see the same state). Under torch.compile, writing `.grad` before a step is a pending
    parameter mutation, which breaks the graph; `Adam.step` itself adds a graph break on either side
    (torch/optim/optimizer.py `_use_grad_for_differentiable`, pytorch#104053).
    """
    (group,) = optimizer.param_groups
    if group["amsgrad"] or group["fused"]:
        raise ValueError("the compiled update steps plain Adam (no amsgrad, not fused)")
    parameters = group["params"]
    create_adam_state(optimizer)
    beta1, beta2 = group["betas"]

    def step(gradients: list[Tensor]) -> None:
        states = [optimizer.state[parameter] for parameter in parameters]
        with torch.no_grad():
            adam(parameters, gradients, [state["exp_avg"] for state in states],
                 [state["exp_avg_sq"] for state in states], [], [state["step"] for state in states],
                 foreach=group["foreach"], capturable=group["capturable"], differentiable=group["differentiable"],
                 fused=group["fused"], decoupled_weight_decay=group["decoupled_weight_decay"], amsgrad=False,
                 beta1=beta1, beta2=beta2, lr=group["lr"], weight_decay=group["weight_decay"], eps=group["eps"],
                 maximize=group["maximize"])  # fmt: skip

    return step
