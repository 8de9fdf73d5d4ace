"""Typed views of the training config groups, checked before any training starts, and the one migration of
an old run's saved config.

Today's values live in `conf/`: a default here is only for an option that some files leave out (a
tracker's own settings, which `logger=csv` has none of), never a value that contradicts them. A run saved
before an option existed lacks its key; `migrate_run_config` fills it with the value that does what that
run did (no critic LayerNorm, no averaged actor, no curriculum, ...: `VALUES_BEFORE_THE_OPTION`), so the
run resumes, evaluates and exports as it was trained (tests/rl/test_settings.py reads such a config).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

from rip_torchrl.config import build_dataclass
from rip_torchrl.interface.observation import OBSERVATION_DIM
from rip_torchrl.rl.agents import AlgoConfig

# Each option added after the first runs were saved, with the value that does what a run did before the
# option existed. A new option goes here and in its conf/ file, never as a dataclass default.
VALUES_BEFORE_THE_OPTION: dict[str, Any] = {
    "algo.smoothness_spatial_weight": 0.0,
    "algo.smoothness_temporal_weight": 0.0,
    "algo.smoothness_observation_std": [0.0] * OBSERVATION_DIM,
    "algo.critic_layer_norm": False,
    "algo.actor_average_tau": 1.0,  # the trained actor itself was evaluated and saved
    "algo.critic_privileged": False,
    "algo.critic_hidden_sizes": [],  # the actor's widths
    "algo.anchor_weight": 0.0,
    "algo.actor_zero_at_upright": False,
    "collector.upright_start_fraction": 0.0,
    "collector.upright_start_pendulum_angle": [-0.3, 0.3],
    "collector.upright_start_arm_velocity": [0.0, 0.0],
    "collector.upright_start_pendulum_velocity": [0.0, 0.0],
    "collector.compile_dynamics": False,
    "collector.edge_weighted_randomization": False,
    "replay_buffer.n_steps": 1,
    "train.actor_hold_frames": 0,
    "train.stop_success_rate": math.inf,  # only the window return, max_episodes and max_frames stopped a run
    "train.vectorized_seeds": 1,
}


def migrate_run_config(saved: DictConfig) -> DictConfig:
    """A copy of a run's saved config with each option it predates set to `VALUES_BEFORE_THE_OPTION`; the
    keys it holds are kept. Groups absent from `saved` stay absent (a checkpoint may save `algo` alone)."""
    migrated = OmegaConf.create(OmegaConf.to_container(saved))
    for dotted, value in VALUES_BEFORE_THE_OPTION.items():
        group, key = dotted.split(".")
        if isinstance(migrated.get(group), DictConfig) and key not in migrated[group]:
            migrated[group][key] = value
    return migrated


@dataclass(frozen=True)
class CollectorConfig:
    num_envs: int
    frames_per_batch: int
    init_random_frames: int
    updates_per_frame: float
    # The upright curriculum (rip_torchrl/task/reset.py: UprightCurriculum).
    upright_start_fraction: float
    upright_start_pendulum_angle: tuple[float, float]
    upright_start_arm_velocity: tuple[float, float]
    upright_start_pendulum_velocity: tuple[float, float]
    # torch.compile the training envs' RK4 period (env.compile_dynamics for them alone).
    compile_dynamics: bool
    # The training envs draw env.randomization's offsets from the arcsine law (DomainRandomization.edge_weighted).
    edge_weighted_randomization: bool

    def __post_init__(self) -> None:
        if self.num_envs < 1 or self.frames_per_batch % self.num_envs:
            raise ValueError(
                f"frames_per_batch = {self.frames_per_batch} must be a positive multiple of num_envs = {self.num_envs}"
            )


@dataclass(frozen=True)
class ReplayBufferConfig:
    capacity: int
    batch_size: int
    n_steps: int  # n-step returns (1: the one-step TD target of eq. 9)
    mirror_fraction: float = 0.0  # of each mini-batch mirrored (rip_torchrl/rl/symmetry.py); 0 = none

    def __post_init__(self) -> None:
        for name in ("batch_size", "n_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} = {getattr(self, name)}: expected an integer >= 1")
        if not 0.0 <= self.mirror_fraction <= 1.0:
            raise ValueError(f"mirror_fraction = {self.mirror_fraction}: expected a fraction in [0, 1]")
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
    # the loaded actor's values, so that its first updates do not follow a random critic
    actor_hold_frames: int
    stop_success_rate: float  # stop once an evaluation's success rate reaches this
    # seeds seed, seed + 1, ... trained side by side in this process, their updates stacked (rl/stacked.py)
    vectorized_seeds: int

    def __post_init__(self) -> None:
        if self.vectorized_seeds < 1:
            raise ValueError(f"vectorized_seeds = {self.vectorized_seeds}: expected an integer >= 1")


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
