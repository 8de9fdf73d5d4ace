"""The actor to export: a rip-train run directory or checkpoint, loaded by `rip-eval`'s checkpoint loader.

`rip_torchrl.evaluation.policies.load_checkpoint_actor` rebuilds the network with `make_actor` from the
run's `algo` config and rejects a state dict that does not fit it; this module adds what export needs:
the plain affine layers, the checkpoint's hash and the run's saved config.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from torch import nn
from torchrl.envs import TransformedEnv

from rip_torchrl.evaluation.policies import ActorPolicy, PolicyError, checkpoint_file, load_checkpoint_actor
from rip_torchrl.interface.manifest import sha256_of
from rip_torchrl.rl.agents import deployable_network
from rip_torchrl.rl.run_directory import saved_run_config


@dataclass(frozen=True)
class DenseLayer:
    """One affine layer `y = x @ weight.T + bias` (float32), followed by ReLU unless it is the last."""

    weight: np.ndarray  # [out, in]
    bias: np.ndarray  # [out]


@dataclass(frozen=True)
class ActorSource:
    """A loaded actor and where it came from."""

    policy: ActorPolicy  # the TorchRL actor, deterministic
    network: nn.Sequential  # the plain module it computes (`deployable_network`): float32 [N, 7] -> [N, 1]
    layers: tuple[DenseLayer, ...]
    checkpoint_path: Path
    checkpoint_sha256: str
    run_config: DictConfig | None  # `.hydra/config.yaml` of the run the checkpoint sits in, if any

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """(7, 64, 64, 1) for the seed's actor."""
        return (self.layers[0].weight.shape[1], *(layer.weight.shape[0] for layer in self.layers))


def load_actor_source(path: str | Path, env: TransformedEnv) -> ActorSource:
    """The actor in `path` (a run directory: its best.pt, else actor.pt, else last.pt), or a PolicyError."""
    path = Path(path)
    if not path.exists():
        raise PolicyError(f"checkpoint = {path}: no such file or run directory")
    file = checkpoint_file(path)
    policy = load_checkpoint_actor(file, env)
    network = deployable_network(policy.actor.module)
    layers = dense_layers(network, file)
    for index, layer in enumerate(layers):
        if not (np.isfinite(layer.weight).all() and np.isfinite(layer.bias).all()):
            raise PolicyError(f"{file}: layer {index} of the actor holds NaN or inf")
    saved = saved_run_config(file)
    return ActorSource(
        policy=policy,
        network=network,
        layers=layers,
        checkpoint_path=file,
        checkpoint_sha256=sha256_of(file),
        run_config=None if saved is None else saved[0],
    )


def dense_layers(network: nn.Module, file: Path) -> tuple[DenseLayer, ...]:
    """The affine layers of the deterministic actor `Sequential(MLP(Linear, ReLU, ..., Linear), Tanh)`."""
    shape_error = PolicyError(
        f"{file}: only the deterministic TD3/DDPG actor, Sequential(MLP of Linear and ReLU, Tanh), "
        f"can be exported; this checkpoint holds {type(network).__name__}"
    )
    if not isinstance(network, nn.Sequential) or len(network) != 2 or not isinstance(network[1], nn.Tanh):
        raise shape_error
    modules = list(network[0])
    linears, activations = modules[0::2], modules[1::2]
    if (
        len(linears) != len(activations) + 1
        or not all(isinstance(module, nn.Linear) for module in linears)
        or not all(isinstance(module, nn.ReLU) for module in activations)
    ):
        raise shape_error
    return tuple(
        DenseLayer(
            weight=linear.weight.detach().to(torch.float32).numpy().copy(),
            bias=linear.bias.detach().to(torch.float32).numpy().copy(),
        )
        for linear in linears
    )
