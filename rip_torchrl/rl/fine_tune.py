"""Starting a run from a trained agent (`rip-train init_from=<run dir | .pt>`): fine-tuning on another plant.

A full training checkpoint (`last.pt`, or `agent.pt`: the same without the replay buffer, written when a
run ends) brings the critics, their targets, both optimizers and the averaged actor, which the new run's
actor and target actor start from too (and, from `last.pt` on request, the replay buffer); an actor file
(`best.pt`, `actor.pt`) brings the actor alone, and the critics start fresh. The new run has its own
directory, counters and schedule; its config records `init_from`, and `rip-export` copies that config
into the export.

`algo.anchor_weight` > 0 keeps the fine-tuned actor near where it started (`make_anchor_penalty`, as TD3+BC
keeps an actor near its data): a fresh replay buffer of near-deterministic transitions gives the critics
little to say about other actions, and without the anchor the actor followed them away from a policy that
already worked (BENCHMARKS.md, fine-tuning).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn

from rip_torchrl.rl import checkpoint
from rip_torchrl.rl.checkpoint import CheckpointError

# What a run directory is started from, first found first: the whole agent, then the actor alone.
RUN_FILES = ("last.pt", "agent.pt", "best.pt")


@dataclass(frozen=True)
class InitialAgent:
    path: Path
    state: dict[str, Any]

    @property
    def full(self) -> bool:
        """A whole agent (critics, targets, optimizers), not an actor alone."""
        return "loss" in self.state


def initial_agent_file(init_from: str) -> Path:
    """The checkpoint file `init_from` names: a run directory's first of `RUN_FILES`, or the file itself
    (checked without reading it, before a run directory is used)."""
    path = Path(init_from)
    if path.is_dir():
        found = [path / name for name in RUN_FILES if (path / name).is_file()]
        if not found:
            raise CheckpointError(f"init_from = {init_from}: a directory without {', '.join(RUN_FILES)} "
                                  "(not a rip-train run directory)")  # fmt: skip
        return found[0]
    return checkpoint.require_file(path)


def load_initial_agent(init_from: str) -> InitialAgent:
    """The agent in `init_from` (`initial_agent_file`)."""
    path = initial_agent_file(init_from)
    state = checkpoint.load(path)
    if "loss" not in state and "actor" not in state:
        raise CheckpointError(f"init_from = {path}: holds neither an agent ('loss') nor an actor ('actor')")
    return InitialAgent(path, state)


def from_averaged_actor(state: dict[str, Any]) -> dict[str, Any]:
    """The loss state of a whole agent with its trained actor and target actor replaced by the averaged
    actor: the one that was evaluated, saved and exported, and that a fine-tune should start from (the
    trained actor of a late checkpoint can be far worse than its average)."""
    loss = dict(state["loss"])
    for key, value in state["actor"].items():
        for prefix in ("actor_network_params.", "target_actor_network_params."):
            if prefix + key in loss:
                loss[prefix + key] = value
    return loss


def load_into(module: nn.Module, state: dict[str, Any], what: str, path: Path) -> None:
    """`module.load_state_dict(state)`, with a size mismatch reported as one line naming `what`."""
    try:
        module.load_state_dict(state)
    except RuntimeError as error:
        shapes = str(error).splitlines()[-1].strip() if str(error) else ""
        raise CheckpointError(
            f"init_from = {path}: its {what} does not fit this run's algo (another algo.hidden_sizes, "
            f"algo.actor_zero_at_upright or algorithm?): {shapes}"
        ) from None


def load_replay_buffer(buffer: Any, initial: InitialAgent) -> None:
    """init_from_replay_buffer: start `buffer` with the source run's transitions (only a last.pt holds them)."""
    if "replay_buffer" not in initial.state:
        raise CheckpointError(f"init_from_replay_buffer: {initial.path} holds no replay buffer (only last.pt does)")
    buffer.load_state_dict(initial.state["replay_buffer"])


def make_anchor_penalty(anchor: nn.Module, weight: float) -> Callable[..., Tensor]:
    """`penalty(sample, act)`: `weight` * mean (act(s) - anchor(s))^2 over the sample's observations, with
    `anchor` the frozen starting actor's network (`Learner.anchor`)."""

    def penalty(sample: TensorDictBase, act: Callable[[Tensor], Tensor]) -> Tensor:
        observation = sample["observation"]
        with torch.no_grad():
            target = anchor(observation)
        return weight * (act(observation) - target).pow(2).mean()

    return penalty
