"""The actor to export: read from a rip-train run directory or an actor checkpoint (`actor.pt`, `best.pt`).

`rip_torchrl.train.save_actor` writes `{"actor": state_dict, "algo": vars(AlgoConfig), "frames": int}`;
the network is rebuilt with `make_actor` from the `algo` entry, so a state dict that does not fit the
architecture the entry describes is rejected with the mismatching parameters named.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded

from rip_torchrl.config import ConfigError, build_dataclass
from rip_torchrl.envs.transforms import OBSERVATION_DIM
from rip_torchrl.export.files import sha256_of
from rip_torchrl.rl import checkpoint
from rip_torchrl.rl.agents import AlgoConfig, make_actor
from rip_torchrl.rl.checkpoint import CheckpointError

ACTION_DIM = 1
EXPORTABLE_ALGORITHMS = ("td3", "ddpg")  # deterministic actors; SAC's is a distribution


@dataclass(frozen=True)
class DenseLayer:
    """One affine layer `y = x @ weight.T + bias` (float32), followed by ReLU unless it is the last."""

    weight: np.ndarray  # [out, in]
    bias: np.ndarray  # [out]


@dataclass(frozen=True)
class ActorSource:
    """A loaded actor and where it came from."""

    actor: TensorDictModule  # `observation` -> `action`, as rip-train built it
    network: nn.Sequential  # the plain module inside: float32 [N, 7] -> [N, 1]
    layers: tuple[DenseLayer, ...]
    algo: AlgoConfig
    checkpoint_path: Path
    checkpoint_sha256: str
    frames: int | None
    run_dir: Path | None  # the rip-train run directory, when the checkpoint sits in one
    run_config: DictConfig | None  # its `.hydra/config.yaml`

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """(7, 64, 64, 1) for the seed's actor."""
        return (self.layers[0].weight.shape[1], *(layer.weight.shape[0] for layer in self.layers))


def resolve_checkpoint(path: str | Path, actor_file: str = "actor.pt") -> Path:
    """The actor checkpoint file: `path` itself, or `path/actor_file` for a run directory."""
    path = Path(path)
    if path.is_dir():
        candidate = path / actor_file
        if not candidate.is_file():
            present = sorted(p.name for p in path.glob("*.pt")) or ["none"]
            raise CheckpointError(
                f"{path}: run directory without {actor_file} (checkpoints present: {', '.join(present)})"
            )
        return candidate
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file or run directory")
    return path


def load_actor_source(path: str | Path, actor_file: str = "actor.pt") -> ActorSource:
    """The actor in a checkpoint, with clear errors for a missing file, a non-actor checkpoint or a mismatch."""
    checkpoint_path = resolve_checkpoint(path, actor_file)
    payload = checkpoint.load(checkpoint_path)
    if not isinstance(payload, dict) or "actor" not in payload or "algo" not in payload:
        keys = ", ".join(sorted(map(str, payload))) if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(
            f"{checkpoint_path}: not an actor checkpoint (expected 'actor' and 'algo' entries, found {keys}); "
            "pass actor.pt or best.pt from a rip-train run"
        )
    try:
        algo = build_dataclass(AlgoConfig, payload["algo"], "algo")
    except ConfigError as error:
        raise CheckpointError(f"{checkpoint_path}: bad 'algo' entry: {error}") from None
    if algo.name not in EXPORTABLE_ALGORITHMS:
        raise CheckpointError(
            f"{checkpoint_path}: algo.name = {algo.name!r}; only deterministic actors "
            f"({', '.join(EXPORTABLE_ALGORITHMS)}) can be exported"
        )
    actor = make_actor(algo, Bounded(-1.0, 1.0, (ACTION_DIM,)))
    _load_state_dict(actor, payload["actor"], algo, checkpoint_path)
    actor.eval()
    network = actor.module
    run_dir = checkpoint_path.parent
    saved_config = run_dir / ".hydra" / "config.yaml"
    return ActorSource(
        actor=actor,
        network=network,
        layers=dense_layers(network),
        algo=algo,
        checkpoint_path=checkpoint_path,
        checkpoint_sha256=sha256_of(checkpoint_path),
        frames=payload.get("frames"),
        run_dir=run_dir if saved_config.is_file() else None,
        run_config=OmegaConf.load(saved_config) if saved_config.is_file() else None,  # type: ignore[arg-type]
    )


def _load_state_dict(actor: TensorDictModule, state: Any, algo: AlgoConfig, path: Path) -> None:
    """`actor.load_state_dict(state)`, with every missing, unexpected or misshaped parameter listed."""
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{path}: the 'actor' entry is not a state dict of tensors")
    expected = {key: tuple(value.shape) for key, value in actor.state_dict().items()}
    found = {key: tuple(value.shape) for key, value in state.items()}
    problems = [f"missing {key} {list(shape)}" for key, shape in expected.items() if key not in found]
    problems += [f"unexpected {key} {list(shape)}" for key, shape in found.items() if key not in expected]
    problems += [
        f"{key} has shape {list(found[key])}, expected {list(shape)}"
        for key, shape in expected.items()
        if key in found and found[key] != shape
    ]
    if problems:
        architecture = " -> ".join(map(str, (OBSERVATION_DIM, *algo.hidden_sizes, ACTION_DIM)))
        raise CheckpointError(
            f"{path}: the actor does not have the architecture its 'algo' entry describes "
            f"({architecture}, ReLU, tanh output): {'; '.join(problems)}"
        )
    actor.load_state_dict(state)
    for key, value in state.items():
        if not torch.isfinite(value).all():
            raise CheckpointError(f"{path}: parameter {key} holds NaN or inf")


def dense_layers(network: nn.Sequential) -> tuple[DenseLayer, ...]:
    """The affine layers of `MLP(Linear, ReLU, ..., Linear)` + `Tanh`, checked to be exactly that shape."""
    if len(network) != 2 or not isinstance(network[1], nn.Tanh):
        raise CheckpointError(f"expected Sequential(MLP, Tanh), got {network}")
    modules = list(network[0])
    linears = modules[0::2]
    activations = modules[1::2]
    if not all(isinstance(m, nn.Linear) for m in linears) or not all(isinstance(m, nn.ReLU) for m in activations):
        raise CheckpointError(f"expected alternating Linear and ReLU layers, got {network[0]}")
    if len(linears) != len(activations) + 1:
        raise CheckpointError(f"expected the MLP to end with a Linear layer, got {network[0]}")
    return tuple(
        DenseLayer(
            weight=linear.weight.detach().to(torch.float32).numpy().copy(),
            bias=linear.bias.detach().to(torch.float32).numpy().copy(),
        )
        for linear in linears
    )
