"""The learner: everything that learns from replayed transitions, in one object.

`make_learner(settings, action_spec)` builds the actor, the critics, the TorchRL loss with its target
networks, the two Adam optimizers, the (compiled) gradient step and the averaged actor. `Learner.update`
takes one mini-batch: a critic step, and every `algo.policy_delay` updates an actor step followed by the
soft target update and the averaged actor. `actor_state` / `agent_state` / `load_agent_state` are the one
writer and reader of what a checkpoint holds of it (`rl/checkpoint.py` writes the files).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import TensorSpec

from rip_torchrl.rl import fine_tune
from rip_torchrl.rl.agents import (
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
        self._gradient_step = make_update(
            self.loss, self.actor_optimizer, self.critic_optimizer, critic_loss_keys(algo), optim.grad_clip,
            settings.train.compile_update, make_smoothness_penalty(algo, self.actor.module),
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
        return {**self.actor_state(frames), "loss": self.loss.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict()}  # fmt: skip

    def load_agent_state(self, state: dict[str, Any], fine_tuning_from: Path | None = None) -> None:
        """Continue from an `agent_state` (or a last.pt). From another run (`fine_tuning_from`, init_from)
        the trained actor restarts at that run's averaged actor; a resume restores it exactly."""
        if fine_tuning_from is None:
            self.loss.load_state_dict(state["loss"])
        else:
            fine_tune.load_into(self.loss, fine_tune.from_averaged_actor(state), "agent", fine_tuning_from)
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


def make_update(loss, actor_optimizer, critic_optimizer, critic_keys: tuple[str, ...], grad_clip: float,
                compile_update: bool, actor_penalty: Callable[[TensorDictBase], Tensor] | None = None, *,
                critic_loss: Callable[[TensorDictBase], dict[str, Tensor]],
                ) -> Callable[[TensorDictBase, bool], dict[str, Tensor]]:  # fmt: skip
    """`update(sample, update_actor)`: one critic step, and with `update_actor` one actor step too.

    `loss(sample)` gives every term; `critic_loss(sample)` (`make_critic_loss`) only the
    `critic_keys` terms, which is all a step without the actor needs. `actor_penalty(sample)` (the
    smoothness terms) is added to the actor's loss and logged as `loss_smoothness`.

    TorchRL's losses detach the critic inside the actor loss and the actor
    inside the critic target, so one backward pass gives each network its own
    gradient; stepping before the second backward would invalidate the graph.
    With `compile_update` the whole step (losses, backward, clipping, Adam)
    goes through torch.compile: the networks are tiny, so Python and
    tensordict overhead, not arithmetic, set the speed. Dynamo splits it at
    `backward()` into two graphs, and each piece costs a guarded cache lookup;
    `_in_graph_step` keeps the optimizer steps from splitting it further.
    """
    critic_params = [p for group in critic_optimizer.param_groups for p in group["params"]]
    actor_params = [p for group in actor_optimizer.param_groups for p in group["params"]]
    all_params = critic_params + actor_params
    step_critics, step_actor = (
        (_in_graph_step(critic_optimizer), _in_graph_step(actor_optimizer))
        if compile_update
        else (critic_optimizer.step, actor_optimizer.step)
    )

    def update(sample: TensorDictBase, update_actor: bool) -> dict[str, Tensor]:
        if update_actor:
            loss_values = loss(sample)
            logged = {key: loss_values[key] for key in (*critic_keys, "loss_actor")}
        else:
            logged = critic_loss(sample)
        if update_actor and actor_penalty is not None:
            logged["loss_smoothness"] = actor_penalty(sample)
        total = sum(logged.values())
        for parameter in all_params:  # Optimizer.zero_grad is not traced: it would split the graph twice more
            parameter.grad = None
        total.backward()
        torch.nn.utils.clip_grad_norm_(critic_params, grad_clip)
        step_critics()
        if update_actor:
            torch.nn.utils.clip_grad_norm_(actor_params, grad_clip)
            step_actor()
        return {key: value.detach() for key, value in logged.items()}

    if not compile_update:
        return update
    # The loss modules and optimizers keep their structure for the whole run (only tensor values change),
    # so the guards on them are skipped: evaluating them was a fifth of the compiled step's time.
    return torch.compile(update, options={"guard_filter_fn": torch.compiler.skip_guard_on_all_nn_modules_unsafe})


def _in_graph_step(optimizer: torch.optim.Optimizer) -> Callable[[], None]:
    """`optimizer.step()` for use inside torch.compile, without the graph breaks around it.

    `Optimizer.step` is wrapped so that it runs with grad disabled behind a graph break on each
    side (torch/optim/optimizer.py `_use_grad_for_differentiable`, pytorch#104053); with two
    optimizers that cut the post-backward graph into five pieces. The undecorated step under our
    own `no_grad` is the same arithmetic in one piece: 7 % less time per update (in-process A/B).
    """
    undecorated = inspect.unwrap(type(optimizer).step)

    def step() -> None:
        with torch.no_grad():
            undecorated(optimizer)

    return step
