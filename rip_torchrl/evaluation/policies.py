"""Every controller `rip-eval` can run, behind one interface.

A `Policy` is called once per control period on the env's tensordict (batch
[N]) and returns normalized actions [N, 1] in [-1, 1]. The tensordict holds
both the true plant `state` and the sensors' view (`observation`, eq. 16, and
the measured angles and velocities), so learned policies read the
observation while the classical baseline can read a state vector.

Kinds (`policy=<kind> path=<file>`):
- `checkpoint`: a `rip-train` run directory (its `best.pt`, else `actor.pt`, else `last.pt`) or one
  of those files; the network is rebuilt by `rl.agents.make_actor` from the run's `algo` config;
- `onnx`, `int8`, `c`: exported actors run by `rip_torchrl.export.runtime` (onnxruntime, the int8
  reference, the C source compiled for the host);
- `baseline`: `control.baseline.EnergySwingUpLQR` on the measured angles and velocities and the
  motor current (a current sense resistor is cheap; the rest is what the encoders give).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.envs import ExplorationType, TransformedEnv, set_exploration_type

from rip_torchrl.config import ConfigError, build_dataclass
from rip_torchrl.control.baseline import EnergySwingUpLQR
from rip_torchrl.errors import RipError
from rip_torchrl.interface.observation import OBSERVATION_DIM
from rip_torchrl.rl import checkpoint
from rip_torchrl.rl.agents import AlgoConfig, make_actor
from rip_torchrl.rl.run_directory import saved_run_config
from rip_torchrl.rl.settings import migrate_run_config

POLICY_KINDS = ("checkpoint", "onnx", "int8", "c", "baseline")
# A run directory's actor files, in the order `policy=checkpoint path=<run dir>` looks for them.
RUN_ACTOR_FILES = ("best.pt", "actor.pt", "last.pt")
# Loader of each exported kind in `rip_torchrl.export.runtime`: numpy float32 [N, 7] -> [N, 1].
RUNTIME_CLASSES = {"onnx": "OnnxActor", "int8": "Int8Actor", "c": "CActor"}
_PROBE_BATCH = 3


class PolicyError(RipError, ValueError):
    """A policy cannot be loaded or does not map observations [N, 7] to actions [N, 1]."""


class Policy(Protocol):
    name: str

    def __call__(self, tensordict: TensorDictBase) -> Tensor:
        """Normalized actions [N, 1] for the env tensordict of batch [N]."""
        ...


class ActorPolicy:
    """A TorchRL actor module (`observation` -> `action`), run deterministically."""

    def __init__(self, actor: torch.nn.Module, name: str) -> None:
        self.actor = actor.eval()
        self.name = name

    def __call__(self, tensordict: TensorDictBase) -> Tensor:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.actor(tensordict.select("observation"))["action"]


class ArrayPolicy:
    """A numpy actor (float32 observation [N, 7] -> action [N, 1]), e.g. an exported file's runtime."""

    def __init__(self, actor: Callable[[np.ndarray], np.ndarray], name: str) -> None:
        self.actor = actor
        self.name = name

    def __call__(self, tensordict: TensorDictBase) -> Tensor:
        observation = tensordict["observation"].detach().numpy().astype(np.float32)
        return torch.from_numpy(np.asarray(self.actor(observation), dtype=np.float32))


class BaselinePolicy:
    """`EnergySwingUpLQR` on [measured theta, measured phi, estimated dtheta, estimated dphi, current]."""

    def __init__(self, controller: EnergySwingUpLQR) -> None:
        self.controller = controller
        self.name = "baseline (energy swing-up + LQR)"

    def __call__(self, tensordict: TensorDictBase) -> Tensor:
        measured = [tensordict[key] for key in ("arm_angle", "pendulum_angle", "arm_velocity", "pendulum_velocity")]
        current = tensordict["state"][..., 4:5]
        return self.controller(torch.cat((*measured, current), dim=-1))


def infer_policy_kind(path: str | Path | None) -> str:
    """The policy kind of a file, for a `rip-eval` without `policy=`: no path is the baseline, a run
    directory or .pt a checkpoint, .onnx an ONNX model, .c a C source and the int8 model's .json int8."""
    if path is None:
        return "baseline"
    path = Path(path)
    by_suffix = {".pt": "checkpoint", ".onnx": "onnx", ".c": "c", ".json": "int8"}
    if path.is_dir():
        return "checkpoint"
    if path.suffix in by_suffix:
        return by_suffix[path.suffix]
    raise PolicyError(f"path = {path}: cannot tell its policy kind from the name (.pt, .onnx, .c, .json or a run "
                      f"directory); give policy=<{'|'.join(POLICY_KINDS)}>")  # fmt: skip


def load_policy(kind: str, path: str | Path | None, env: TransformedEnv) -> Policy:
    """The policy of `kind` (see `POLICY_KINDS`) from `path`, checked on a probe batch of observations."""
    if kind not in POLICY_KINDS:
        raise PolicyError(f"policy = {kind!r}: expected one of {', '.join(POLICY_KINDS)}")
    if kind == "baseline":
        base = env.base_env
        return BaselinePolicy(EnergySwingUpLQR(base.plant, base.period, base.simulator))
    if path is None:
        raise PolicyError(f"policy = {kind}: give the file with path=<file>")
    path = Path(path)
    if not path.exists():
        raise PolicyError(f"policy = {kind}: {path}: no such file or directory")
    if kind == "checkpoint":
        policy: Policy = load_checkpoint_actor(path, env)
    else:
        policy = ArrayPolicy(_runtime_actor(kind, path), name=f"{kind} {path}")
    _check_shapes(policy, path)
    return policy


def checkpoint_file(path: Path) -> Path:
    """`path` itself, or a run directory's first file of `RUN_ACTOR_FILES`."""
    if path.is_file():
        return path
    for name in RUN_ACTOR_FILES:
        if (path / name).is_file():
            return path / name
    raise PolicyError(f"policy = checkpoint: {path} holds none of {', '.join(RUN_ACTOR_FILES)}")


def load_checkpoint_actor(path: Path, env: TransformedEnv) -> ActorPolicy:
    """The actor of a `rip-train` checkpoint: `actor.pt`, `best.pt` and `last.pt` hold its weights
    under `actor` (the averaged actor, `algo.actor_average_tau`); a `last.pt` from before that key
    only the loss module, whose trained actor is under `actor_network_params.`."""
    file = checkpoint_file(path)
    try:
        payload = checkpoint.load(file)
    except checkpoint.CheckpointError as error:
        raise PolicyError(str(error)) from None
    if not isinstance(payload, dict) or not ({"actor", "loss"} & payload.keys()):
        raise PolicyError(f"{file}: not a rip-train checkpoint (expected an 'actor' or 'loss' entry)")
    algo = _algo_config(file, payload)
    actor = make_actor(algo, env.action_spec_unbatched)
    if "actor" in payload:
        weights = payload["actor"]
    else:
        prefix = "actor_network_params."
        weights = {key[len(prefix) :]: value for key, value in payload["loss"].items() if key.startswith(prefix)}
    try:
        actor.load_state_dict(weights)
    except RuntimeError as error:
        raise PolicyError(
            f"{file}: the saved actor does not fit `algo` = {algo.name} {list(algo.hidden_sizes)} with "
            f"observation [N, {OBSERVATION_DIM}] -> action [N, 1]: {error}"
        ) from None
    return ActorPolicy(actor, name=f"checkpoint {file}")


def _algo_config(file: Path, payload: dict) -> AlgoConfig:
    """The actor's architecture: the run's `.hydra/config.yaml`, else what the checkpoint saved with it
    (either migrated to today's options)."""
    saved = saved_run_config(file)
    if saved is not None:
        node, source = saved[0].get("algo"), str(saved[1])
    else:
        node, source = payload.get("algo") or payload.get("config", {}).get("algo"), str(file)
    if node is None:
        raise PolicyError(
            f"{file}: no `algo` section (looked in {file.parent / '.hydra' / 'config.yaml'} and in the checkpoint)"
        )
    try:
        return build_dataclass(AlgoConfig, migrate_run_config(OmegaConf.create({"algo": node})).algo, f"{source}: algo")
    except ConfigError as error:
        raise PolicyError(str(error)) from None


def _runtime_actor(kind: str, path: Path) -> Callable[[np.ndarray], np.ndarray]:
    try:
        runtime = importlib.import_module("rip_torchrl.export.runtime")
    except ImportError as error:
        raise PolicyError(
            f"policy = {kind} needs rip_torchrl.export.runtime, which cannot be imported: {error}"
        ) from None
    try:
        return getattr(runtime, RUNTIME_CLASSES[kind])(path)
    except Exception as error:  # the runtimes raise their own types for a file they cannot load
        if "INVALID_PROTOBUF" in str(error):  # onnxruntime's words for bytes that are no ONNX model
            raise PolicyError(f"policy = {kind}: {path}: not an ONNX model (it does not parse as one)") from None
        raise PolicyError(f"policy = {kind}: {path}: cannot load ({type(error).__name__}: {error})") from None


def _check_shapes(policy: Policy, path: Path) -> None:
    """Run the policy on a probe batch of observations [3, 7]; it must answer actions [3, 1]."""
    probe = TensorDict({"observation": torch.zeros(_PROBE_BATCH, OBSERVATION_DIM)}, batch_size=[_PROBE_BATCH])
    try:
        action = policy(probe)
    except Exception as error:  # onnxruntime, the C runtime and torch each raise their own types
        raise PolicyError(
            f"{path}: the policy does not take observations float32 [N, {OBSERVATION_DIM}] "
            f"({type(error).__name__}: {error})"
        ) from None
    if tuple(action.shape) != (_PROBE_BATCH, 1):
        raise PolicyError(
            f"{path}: the policy answered shape {list(action.shape)} for observations [{_PROBE_BATCH}, "
            f"{OBSERVATION_DIM}]; expected actions [{_PROBE_BATCH}, 1]"
        )
