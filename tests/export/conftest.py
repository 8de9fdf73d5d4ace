"""Shared fixtures: a randomly initialised actor saved as rip-train saves `actor.pt`, and one export of it."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import ActorPolicy
from rip_torchrl.export.rollouts import closed_loop_observations
from rip_torchrl.rl.agents import AlgoConfig, make_actor
from rip_torchrl.rl.checkpoint import atomic_save

# 1 s episodes keep closed-loop rollouts short; 10,000 observations are then 50 episodes of 200 steps.
SHORT_EPISODES = "env.episode_time=1.0"
PARITY_OBSERVATIONS = 10_000


def export_config(*overrides: str) -> DictConfig:
    """`conf/export.yaml` with overrides, composed as `rip-export` composes it."""
    return compose_config(overrides, config_name="export")


def run_export_cli(*overrides: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """`rip-export` through its real CLI (`python -m` so the test venv's interpreter runs it)."""
    command = [sys.executable, "-m", "rip_torchrl.export.cli", *overrides]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def save_actor_checkpoint(
    path: Path, hidden_sizes=(64, 64), algo_hidden_sizes=None, seed: int = 0, algo_config: DictConfig | None = None
) -> Path:
    """A random actor saved like `rip_torchrl.train.save_actor`, built from `algo_config` (the default run's
    `algo` unless given: a plant may change it); `algo_hidden_sizes` may disagree with it."""
    algo = build_dataclass(AlgoConfig, algo_config if algo_config is not None else compose_config().algo, "algo")
    torch.manual_seed(seed)
    actor = make_actor(AlgoConfig(**{**vars(algo), "hidden_sizes": tuple(hidden_sizes)}), Bounded(-1.0, 1.0, (1,)))
    saved_algo = {**vars(algo), "hidden_sizes": tuple(algo_hidden_sizes or hidden_sizes)}
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_save({"actor": actor.state_dict(), "algo": saved_algo, "frames": 0}, path)
    return path


def make_run_directory(run_dir: Path, *overrides: str) -> Path:
    """A rip-train-shaped run directory: `.hydra/config.yaml` (composed with `overrides` on the export's own
    reward and env groups, so the export config differs from the run's only where a test says) and `actor.pt`."""
    (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
    run_config = compose_config(["reward=default", "env=default", *overrides])
    OmegaConf.save(run_config, run_dir / ".hydra" / "config.yaml")
    return save_actor_checkpoint(run_dir / "actor.pt", algo_config=run_config.algo)


@pytest.fixture(scope="session")
def actor_checkpoint(tmp_path_factory) -> Path:
    """`actor.pt` of a random actor in a run directory whose config has 1 s episodes, with one logged scalar."""
    run_dir = tmp_path_factory.mktemp("run")
    (run_dir / "logs" / "scalars" / "eval").mkdir(parents=True)
    (run_dir / "logs" / "scalars" / "eval" / "return.csv").write_text("10000,120.5\n20000,310.25\n")
    return make_run_directory(run_dir, SHORT_EPISODES)


@pytest.fixture(scope="session")
def actor_network(actor_checkpoint) -> torch.nn.Module:
    """The plain float network in the checkpoint (the PyTorch reference)."""
    payload = torch.load(actor_checkpoint, weights_only=False)
    actor = make_actor(build_dataclass(AlgoConfig, payload["algo"], "algo"), Bounded(-1.0, 1.0, (1,)))
    actor.load_state_dict(payload["actor"])
    return actor.module.eval()


@pytest.fixture(scope="session")
def exported(tmp_path_factory, actor_checkpoint) -> Path:
    """One full `rip-export` run on the random actor: 10,000 observations, 4 validation episodes."""
    out = tmp_path_factory.mktemp("export")
    result = run_export_cli(
        f"checkpoint={actor_checkpoint}",
        f"out={out}",
        SHORT_EPISODES,
        f"export.observations={PARITY_OBSERVATIONS}",
        "export.validation_episodes=4",
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return out


@pytest.fixture(scope="session")
def closed_loop_obs(actor_network) -> np.ndarray:
    """10,000 observations the actor meets in closed loop (seed 7, not the export's calibration seed)."""
    cfg = compose_config([SHORT_EPISODES])
    env = make_env(cfg, batch_size=(PARITY_OBSERVATIONS // 200,), seed=7)
    actor = TensorDictModule(actor_network, in_keys=["observation"], out_keys=["action"])
    return closed_loop_observations(env, ActorPolicy(actor, "random actor"), PARITY_OBSERVATIONS, seed=7)


@pytest.fixture(scope="session")
def torch_actions(actor_network, closed_loop_obs) -> np.ndarray:
    with torch.no_grad():
        return actor_network(torch.from_numpy(closed_loop_obs)).numpy()
