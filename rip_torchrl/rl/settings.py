"""Typed views of the training config groups, checked before any training starts.

How old runs stay readable: every option added after the first runs were saved has, as its dataclass
default, the value that does what runs did before it existed (no critic LayerNorm, no averaged actor, no
curriculum, no smoothness penalty, one-step targets, ...); the YAML files hold today's values. A run's saved
`.hydra/config.yaml` that lacks a key therefore resumes, evaluates and exports as it was trained
(tests/rl/test_settings.py reads such a config).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass

from omegaconf import DictConfig

from rip_torchrl.config import build_dataclass
from rip_torchrl.rl.agents import AlgoConfig


@dataclass(frozen=True)
class CollectorConfig:
    num_envs: int
    frames_per_batch: int
    init_random_frames: int
    updates_per_frame: float
    # The upright curriculum (rip_torchrl/task/reset.py: UprightCurriculum); old runs' configs lack the keys.
    upright_start_fraction: float = 0.0
    upright_start_pendulum_angle: tuple[float, float] = (-0.3, 0.3)
    upright_start_arm_velocity: tuple[float, float] = (0.0, 0.0)
    upright_start_pendulum_velocity: tuple[float, float] = (0.0, 0.0)
    # torch.compile the training envs' RK4 period (env.compile_dynamics for them alone); old configs lack it.
    compile_dynamics: bool = False
    # The training envs draw env.randomization's offsets from the arcsine law (DomainRandomization.edge_weighted).
    edge_weighted_randomization: bool = False

    def __post_init__(self) -> None:
        if self.num_envs < 1 or self.frames_per_batch % self.num_envs:
            raise ValueError(
                f"frames_per_batch = {self.frames_per_batch} must be a positive multiple of num_envs = {self.num_envs}"
            )


@dataclass(frozen=True)
class ReplayBufferConfig:
    capacity: int
    batch_size: int
    n_steps: int = 1  # n-step returns (1: the one-step TD target of eq. 9); old runs' configs lack the key

    def __post_init__(self) -> None:
        for name in ("batch_size", "n_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} = {getattr(self, name)}: expected an integer >= 1")
        if self.capacity < self.batch_size:
            raise ValueError(f"capacity = {self.capacity}: must hold at least one batch ({self.batch_size})")


@dataclass(frozen=True)
class OptimConfig:
    actor_lr: float
    critic_lr: float
    grad_clip: float


TRACKING_BACKENDS = ("csv", "tensorboard", "wandb", "mlflow")


@dataclass(frozen=True)
class LoggerConfig:
    """`logs/scalars/*.csv` always; `backend` adds a tracker beside them (rl/tracking.py)."""

    backend: str
    log_every_frames: int
    project: str = "rip_torchrl"  # the wandb project, the mlflow experiment
    offline: bool = True  # wandb: write the run under <run dir>/wandb (`wandb sync` uploads it later)
    tracking_uri: str | None = None  # mlflow: a server or database; None = sqlite in the run directory

    def __post_init__(self) -> None:
        if self.backend not in TRACKING_BACKENDS:
            raise ValueError(f"backend = {self.backend!r}: expected one of {', '.join(TRACKING_BACKENDS)}")
        if self.backend != "csv" and importlib.util.find_spec(self.backend) is None:
            raise ValueError(f"backend = {self.backend}: the {self.backend} package is not installed "
                             "(pip install 'rip_torchrl[tracking]', or logger=csv)")  # fmt: skip


@dataclass(frozen=True)
class TrainConfig:
    """Stopping (Table II: max 1000 episodes, window 10, stop at 860), evaluation and checkpoints."""

    max_episodes: int
    window: int
    stop_return: float
    max_frames: int
    eval_every_frames: int
    eval_episodes: int
    checkpoint_every_frames: int
    threads: int
    compile_update: bool
    # frames during which only the critics learn: after init_from=<an actor file>, fresh critics first learn
    # the loaded actor's values, so that its first updates do not follow a random critic (older configs: 0)
    actor_hold_frames: int = 0
    # stop once an evaluation's success rate reaches this (older configs: never, only the window return,
    # max_episodes and max_frames stopped a run)
    stop_success_rate: float = math.inf


@dataclass(frozen=True)
class Settings:
    algo: AlgoConfig
    collector: CollectorConfig
    replay_buffer: ReplayBufferConfig
    optim: OptimConfig
    logger: LoggerConfig
    train: TrainConfig

    @classmethod
    def from_config(cls, cfg: DictConfig) -> Settings:
        return cls(
            algo=build_dataclass(AlgoConfig, cfg.algo, "algo"),
            collector=build_dataclass(CollectorConfig, cfg.collector, "collector"),
            replay_buffer=build_dataclass(ReplayBufferConfig, cfg.replay_buffer, "replay_buffer"),
            optim=build_dataclass(OptimConfig, cfg.optim, "optim"),
            logger=build_dataclass(LoggerConfig, cfg.logger, "logger"),
            train=build_dataclass(TrainConfig, cfg.train, "train"),
        )
