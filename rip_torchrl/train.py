"""`rip-train`: TD3 (or DDPG, SAC) swing-up and balance, configured by Hydra.

One training step, top to bottom: the collector steps `collector.num_envs`
envs with the exploration policy and hands over a batch; the batch goes into
the replay buffer; for each collected frame `collector.updates_per_frame`
mini-batches are sampled and the critics take a gradient step on each; every
`algo.policy_delay` steps the actor takes one, and the target networks and the
averaged actor (`algo.actor_average_tau`: the actor that is evaluated, saved and
exported) follow by a soft update. Finished episodes that started from the
seed's reset (not from the upright curriculum) feed the window mean that the
seed's stopping rule reads.
"""

from __future__ import annotations

import importlib.metadata
import json
import logging
import math
import platform
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import InitTracker, RewardSum, TransformedEnv
from tqdm import tqdm

from rip_torchrl.config import CONFIG_DIR, ConfigError, build_dataclass
from rip_torchrl.envs.factory import make_base_env, make_env
from rip_torchrl.errors import RipError, quiet_on_broken_pipe
from rip_torchrl.evaluation.files import run_hydra_cli, write_json, write_text
from rip_torchrl.evaluation.policies import ActorPolicy
from rip_torchrl.evaluation.rollout import run_episodes
from rip_torchrl.processes import end_with_launcher
from rip_torchrl.rl import checkpoint, fine_tune
from rip_torchrl.rl.agents import AlgoConfig, critic_in_keys, make_exploration_policy
from rip_torchrl.rl.learner import Learner, make_learner
from rip_torchrl.rl.n_step import NStepTransitions
from rip_torchrl.rl.run_directory import (
    RunDirectoryError,
    RunLock,
    check_resume_overrides,
    saved_run_config,
    truncate_csv_logs,
)
from rip_torchrl.rl.settings import CollectorConfig, Settings
from rip_torchrl.rl.stacked import StackedTD3
from rip_torchrl.rl.symmetry import mirror_fraction
from rip_torchrl.rl.tracking import LOG_DIR_NAME, RunLogger, make_logger
from rip_torchrl.task.reset import UprightCurriculum

# What the losses read; everything else the env emits stays out of the buffer.
TRANSITION_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)
# What an asymmetric critic reads beyond them (algo.critic_privileged).
PRIVILEGED_KEYS = ("privileged", ("next", "privileged"))
LAST_CHECKPOINT = "last.pt"
BEST_CHECKPOINT = "best.pt"
FINAL_ACTOR = "actor.pt"
FINAL_AGENT = "agent.pt"  # last.pt without the replay buffer: small enough to ship, what init_from starts from
SUMMARY = "summary.json"  # why and where the run stopped, in how long, with which versions
# conf/config.yaml's hydra.output_subdir: no .hydra/ for a resumed run, whose run dir already has its own.
# Hydra sends this to the console and to the run's train.log (with the time of each line).
log = logging.getLogger("rip-train")
OmegaConf.register_new_resolver("hydra_subdir_unless_resume", lambda resume: None if resume else ".hydra", replace=True)


@dataclass
class Progress:
    """Counters that a resumed run continues from."""

    frames: int = 0
    episodes: int = 0
    updates: int = 0
    recent_returns: list[float] = field(default_factory=list)
    best_eval_return: float = -math.inf
    last_eval_success: float = float("nan")
    elapsed_s: float = 0.0  # wall-clock time spent training, over all resumed segments
    first_full_success_frames: int | None = None  # frames at the first evaluation that succeeded every time

    def record_success(self, success_rate: float) -> None:
        self.last_eval_success = success_rate
        if success_rate >= 1.0 and self.first_full_success_frames is None:
            self.first_full_success_frames = self.frames

    def window_mean(self, window: int) -> float:
        returns = self.recent_returns[-window:]
        return sum(returns) / len(returns) if len(returns) == window else -math.inf


def make_training_env(cfg: DictConfig, num_envs: int, seed: int) -> TransformedEnv:
    """The training env with `episode_reward` (a running episode return) for the stopping rule.

    Its resets follow `collector.upright_start_fraction` (the upright curriculum); `is_init`
    marks each episode's first step, where OU exploration noise restarts. With
    `collector.compile_dynamics` its RK4 period is compiled whatever `env.compile_dynamics` says:
    that option stays off for the evaluation env and every other `make_env`, where a ~15 s
    compile per batch shape would cost more than it saves.
    """
    collector = build_dataclass(CollectorConfig, cfg.collector, "collector")
    if collector.compile_dynamics:
        cfg = OmegaConf.merge(cfg, {"env": {"compile_dynamics": True}})
    env = make_env(cfg, batch_size=(num_envs,), seed=seed)
    env.base_env.reset_distribution = UprightCurriculum(
        env.base_env.reset_distribution,
        collector.upright_start_fraction,
        collector.upright_start_pendulum_angle,
        collector.upright_start_arm_velocity,
        collector.upright_start_pendulum_velocity,
    )
    if collector.edge_weighted_randomization:
        env.base_env.randomization = replace(env.base_env.randomization, edge_weighted=True)
    env.append_transform(RewardSum())
    env.append_transform(InitTracker())
    return env


def transition_keys(algo: AlgoConfig) -> tuple:
    """The entries of a one-step transition that the losses of `algo` read."""
    return TRANSITION_KEYS + (PRIVILEGED_KEYS if "privileged" in critic_in_keys(algo) else ())


def make_replay_buffer(settings: Settings) -> TensorDictReplayBuffer:
    # No batch_size here: the loop draws all of a batch's mini-batches in one `sample(n)` call, which a
    # constructor batch_size would answer with a UserWarning on every run.
    return TensorDictReplayBuffer(storage=LazyTensorStorage(settings.replay_buffer.capacity))


def evaluate(env: TransformedEnv, actor, seed: int) -> tuple[float, float]:
    """(mean return, success rate) of the deterministic actor, one episode per env row, from seeded resets;
    success is rip-eval's rule (`evaluation.metrics.episode_metrics`: held from the swing-up to the end, the
    arm inside its +-pi/3 on every plant, not the plant's wider hardware travel)."""
    trajectories = run_episodes(env, ActorPolicy(actor, "the averaged actor"), seed)
    success = trajectories.metrics()["success"]
    return trajectories.returns.mean().item(), success.float().mean().item()


class StackedAveragedActors:
    """The stacked agents' averaged actors as one `Policy` on an env of K equal blocks of rows, agent k acting
    on block k."""

    name = "the stacked averaged actors"

    def __init__(self, stacked: StackedTD3) -> None:
        self.stacked = stacked

    def __call__(self, tensordict: TensorDictBase) -> Tensor:
        observation = tensordict["observation"]
        blocks = observation.reshape(self.stacked.agents, -1, observation.shape[-1])
        return self.stacked.averaged_actions(blocks).reshape(-1, 1)


def evaluate_stacked(env: TransformedEnv, stacked: StackedTD3, seeds: list[int]) -> list[tuple[float, float]]:
    """`evaluate` of each stacked agent, all in one rollout: `env` has K blocks of a run's evaluation
    episodes, agent k's block drawing the resets `evaluate(..., seed=seeds[k])` would. Per agent (mean return,
    success rate), the same figures as its own evaluation (tests/rl/test_stacked.py)."""
    trajectories = run_episodes(env, StackedAveragedActors(stacked), seeds)
    success = trajectories.metrics()["success"].float().reshape(stacked.agents, -1)
    returns = trajectories.returns.reshape(stacked.agents, -1)
    return list(zip(returns.mean(-1).tolist(), success.mean(-1).tolist(), strict=True))


def next_multiple(frames: int, every: int) -> int:
    """The first multiple of `every` after `frames`."""
    return (frames // every + 1) * every


def run_directory(cfg: DictConfig) -> tuple[Path, DictConfig]:
    """The run directory and its config: Hydra's output dir, or the one named by `resume`.

    A resumed run takes the config it was started with; overrides given with
    `resume=` (e.g. a larger `train.max_frames`) apply on top of it.
    """
    if not cfg.resume:
        return Path(HydraConfig.get().runtime.output_dir), cfg
    run_dir = Path(cfg.resume)
    saved = saved_run_config(run_dir)
    if saved is None:
        raise RunDirectoryError(
            f"resume = {cfg.resume}: not a run directory ({run_dir / '.hydra' / 'config.yaml'} is missing)"
        )
    resumed = saved[0]
    checkpoints = [run_dir / LAST_CHECKPOINT]
    if resumed.train.vectorized_seeds > 1:
        seeds = range(resumed.seed, resumed.seed + resumed.train.vectorized_seeds)
        checkpoints = [run_dir / SEED_DIR.format(seed) / LAST_CHECKPOINT for seed in seeds]
    if not all(path.is_file() for path in checkpoints):
        raise RunDirectoryError(
            f"resume = {cfg.resume}: no {LAST_CHECKPOINT} there (the run never checkpointed); start a new run instead"
        )
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith(("resume=", "hydra."))]
    choices = OmegaConf.load(run_dir / ".hydra" / "hydra.yaml").hydra.runtime.choices
    check_resume_overrides(run_dir, overrides, resumed, choices)
    resumed = OmegaConf.merge(resumed, OmegaConf.from_dotlist([o.lstrip("+") for o in overrides]))
    resumed.resume = str(run_dir)
    return run_dir, resumed


# conf/config.yaml's groups and keys: anything else (`+max_framez=...`) is a typo that would be ignored.
ROOT_KEYS = ("plant", "reward", "env", "algo", "collector", "replay_buffer", "optim", "logger", "seed", "resume",
             "init_from", "init_from_replay_buffer", "train")  # fmt: skip


def check_config(cfg: DictConfig) -> None:
    """Every config mistake as a ConfigError or PlantConfigError, before the run directory is used."""
    unknown = sorted(set(cfg.keys()) - set(ROOT_KEYS))
    if unknown:
        raise ConfigError(f"unknown top-level key(s) {', '.join(unknown)} (known: {', '.join(ROOT_KEYS)})")
    settings = Settings.from_config(cfg)
    reward = make_base_env(cfg).reward_function.weights
    hanging = reward.hanging_value(settings.algo.gamma)
    if reward.termination >= hanging:
        raise ConfigError(f"reward.termination = {reward.termination}: leaving the arm's travel pays more than "
                          f"hanging for ever at algo.gamma = {settings.algo.gamma} ({hanging:.1f}), so an agent "
                          f"that cannot swing up learns to crash the arm; set reward.termination below "
                          f"{hanging:.1f}")  # fmt: skip
    if cfg.get("init_from") and not cfg.get("resume"):
        fine_tune.initial_agent_file(cfg.init_from)  # read once, in _train
    if cfg.train.vectorized_seeds > 1:
        refused = {"algo.name": None if cfg.algo.name == "td3" else cfg.algo.name, "init_from": cfg.get("init_from"),
                   "train.actor_hold_frames": cfg.train.actor_hold_frames}  # fmt: skip
        for key, value in refused.items():
            if value:
                raise ConfigError(f"{key} = {value}: train.vectorized_seeds = {cfg.train.vectorized_seeds} "
                                  "stacks fresh TD3 agents (algo=td3, no init_from, no actor_hold_frames)")  # fmt: skip
    if cfg.algo.get("anchor_weight") and not cfg.get("init_from"):
        raise ConfigError(f"algo.anchor_weight = {cfg.algo.anchor_weight}: pulls the actor toward the one it "
                          "started from, so it needs init_from=<run dir | .pt>")  # fmt: skip


def remove_unused_run_directory(cfg: DictConfig) -> None:
    """A run that stopped on its config leaves no directory: Hydra made it, nothing else wrote there (for a
    resume, Hydra's directory is the resumed run's, which stays, or one Hydra made beside it)."""
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    if cfg.get("resume") and run_dir.resolve() == Path(cfg.resume).resolve():
        return
    if run_dir.is_dir() and {entry.name for entry in run_dir.iterdir()} <= {
        ".hydra",
        f"{HydraConfig.get().job.name}.log",
    }:
        shutil.rmtree(run_dir, ignore_errors=True)


def train(cfg: DictConfig) -> dict:
    """Train until the seed's criterion, max episodes or max frames; returns the run's `summary.json`
    (why it stopped among it). The run directory is locked for the run's duration."""
    run_dir, cfg = run_directory(cfg)
    check_config(cfg)
    with RunLock(run_dir):
        return _train(cfg, run_dir)


def _train(cfg: DictConfig, run_dir: Path) -> dict:
    settings = Settings.from_config(cfg)
    # The networks are small: one intra-op thread is fastest, and more threads
    # spin against each other on a loaded 2-core machine (40x slower updates).
    torch.set_num_threads(settings.train.threads)
    if settings.train.vectorized_seeds > 1:
        return _train_vectorized_seeds(cfg, run_dir, settings)
    initial = fine_tune.load_initial_agent(cfg.init_from) if cfg.get("init_from") and not cfg.resume else None
    run = SeedRun(cfg, run_dir, settings, make_env(cfg, batch_size=(settings.train.eval_episodes,)), initial)
    progress, learner = run.progress, run.learner
    with sigint_flag() as interrupted:
        while True:
            # 1. Collect a batch and store it; count its frames and the finished episodes' returns.
            batch = run.collect()
            # 2. Learn: updates_per_frame gradient steps per collected frame, after the random frames.
            samples = run.samples(batch)
            for sample in () if samples is None else samples.unbind(0):
                progress.updates += 1
                run.losses.update(learner.update(sample, progress.updates, progress.frames))
            # 3. Evaluate the averaged actor, log, decide whether to stop, checkpoint.
            reason = run.after_learning(batch, interrupted.raised)
            if reason:
                return run.finish(reason)


class SeedRun:
    """One seed's run in its run directory: the training env and its collector, the learner, the replay
    buffer, the counters, the schedule, the logger. A single-seed run is one; `train.vectorized_seeds` runs
    several side by side, their learners stepped as one stack."""

    def __init__(self, cfg: DictConfig, run_dir: Path, settings: Settings, eval_env: TransformedEnv | None,
                 initial: fine_tune.InitialAgent | None = None, label: str = "",
                 resume_dir: Path | None = None) -> None:  # fmt: skip
        """`eval_env` evaluates the run (None: its caller evaluates it, `after_learning(evaluated=...)`); `label`
        prefixes its log lines; `resume_dir` (default `run_dir`) is what an interrupted run's message tells the
        user to resume."""
        self.cfg, self.run_dir, self.settings, self.eval_env, self.label = cfg, run_dir, settings, eval_env, label
        self.resume_dir = resume_dir or run_dir
        torch.manual_seed(cfg.seed)
        self.env = make_training_env(cfg, settings.collector.num_envs, seed=cfg.seed)
        self.learner = make_learner(settings, self.env.action_spec_unbatched, initial)
        self.buffer = make_replay_buffer(settings)
        if initial is not None and cfg.get("init_from_replay_buffer"):
            fine_tune.load_replay_buffer(self.buffer, initial)
        if cfg.resume:
            self.progress = progress = resume_from_last_checkpoint(run_dir, self.learner, self.buffer, self.env)
            source = f"resuming at frame {progress.frames:,}"
        else:
            self.progress = progress = Progress()
            source = f"from {initial.path}" if initial else "fresh"
        log.info(f"{label}run dir {run_dir}: {cfg.algo.name} on plant {cfg.plant.name}, seed {cfg.seed}, {source}, "
                 f"up to {settings.train.max_frames:,} frames")  # fmt: skip
        self.collector = Collector(
            self.env,
            make_exploration_policy(settings.algo, self.learner.actor, self.env.action_spec_unbatched),
            frames_per_batch=settings.collector.frames_per_batch,
            total_frames=-1,
            # A run from a trained agent explores with it (and its noise) from the first frame.
            init_random_frames=0 if initial else max(0, settings.collector.init_random_frames - progress.frames),
        )
        self._batches = iter(self.collector)
        self.logger = make_logger(settings.logger, run_dir, OmegaConf.to_container(cfg, resolve=True))
        self.to_transitions = NStepTransitions(settings.replay_buffer.n_steps, settings.algo.gamma)
        self.stored_keys = transition_keys(settings.algo) + self.to_transitions.added_keys
        self.schedule = Schedule(progress.frames, settings)
        self.meter = TrainingMeter(settings, progress, show_bar=not label)
        self.losses: dict[str, Tensor] = {}  # the last value of each loss term, for the log

    def collect(self) -> TensorDictBase:
        """The collector's next batch [num_envs, T], stored in the buffer and counted."""
        batch = next(self._batches)
        transitions = self.to_transitions(batch)
        if transitions is not None:
            self.buffer.extend(transitions.select(*self.stored_keys))
        self.meter.add_batch(batch)
        return batch

    def samples(self, batch: TensorDictBase) -> TensorDictBase | None:
        """This batch's mini-batches [updates, batch size] (None during the random frames). One draw for all
        of them: the buffer does not change between them, so this is the distribution of separate draws
        without their per-call overhead."""
        updates = round(batch.numel() * self.settings.collector.updates_per_frame)
        if self.progress.frames < self.settings.collector.init_random_frames or updates == 0:
            return None
        batch_size = self.settings.replay_buffer.batch_size
        sample = self.buffer.sample(updates * batch_size).reshape(updates, batch_size)
        return mirror_fraction(sample, self.settings.replay_buffer.mirror_fraction)

    @property
    def evaluation_seed(self) -> int:
        """The seed of the evaluation's resets: the same ones at every evaluation of the run."""
        return self.cfg.seed + 10_000

    def evaluation_due(self) -> bool:
        """Whether `after_learning` evaluates at the current frames."""
        return self.schedule.next["eval"] <= self.progress.frames

    def after_learning(self, batch: TensorDictBase, interrupted: bool,
                       evaluated: tuple[float, float] | None = None) -> str:  # fmt: skip
        """Evaluate the averaged actor when due (or take its (return, success rate), `evaluated`, from a
        stacked evaluation), log, checkpoint; why the run stops ("" to go on)."""
        progress, learner, run_dir = self.progress, self.learner, self.run_dir
        self.meter.tick()
        if self.schedule.due("eval", progress.frames):
            actor = learner.averaged_actor.module
            eval_return, success_rate = evaluated or evaluate(self.eval_env, actor, seed=self.evaluation_seed)
            progress.record_success(success_rate)
            self.meter.log_evaluation(self.logger, eval_return)
            log.info(
                f"{self.label}frames {progress.frames:,}: evaluation success {progress.last_eval_success:.2f}, "
                f"return {eval_return:.1f} (best so far {max(eval_return, progress.best_eval_return):.1f})"
            )
            if eval_return > progress.best_eval_return:
                progress.best_eval_return = eval_return
                checkpoint.atomic_save(learner.actor_state(progress.frames), run_dir / BEST_CHECKPOINT)
        if self.schedule.due("log", progress.frames):
            self.meter.log_training(self.logger, self.losses)
        self.meter.show(batch.numel())
        reason = stop_reason(self.settings, progress, interrupted, self.resume_dir)
        if reason or self.schedule.due("checkpoint", progress.frames):
            save_last_checkpoint(run_dir, self.cfg, learner, self.buffer, progress)
        return reason

    def close(self) -> None:
        self.collector.shutdown()
        self.meter.close()
        self.logger.close()

    def finish(self, reason: str) -> dict:
        """Close the run: actor.pt, agent.pt and summary.json (returned)."""
        self.close()
        progress = self.progress
        checkpoint.atomic_save(self.learner.actor_state(progress.frames), self.run_dir / FINAL_ACTOR)
        checkpoint.atomic_save(self.learner.agent_state(progress.frames), self.run_dir / FINAL_AGENT)
        summary = run_summary(reason, progress)
        write_json(self.run_dir / SUMMARY, summary)
        log.info(f"{self.label}stopped: {reason} after {progress.frames} frames, {progress.episodes} episodes; "
                 f"run dir {self.run_dir}")  # fmt: skip
        return summary


class RandomStream:
    """A torch RNG state of its own: code under `with stream:` draws from it, the global state is kept aside."""

    def __init__(self, state: Tensor) -> None:
        self.state = state

    def __enter__(self) -> None:
        self._outer = torch.get_rng_state()
        torch.set_rng_state(self.state)

    def __exit__(self, *exc_info: object) -> None:
        self.state = torch.get_rng_state()
        torch.set_rng_state(self._outer)


SEED_DIR = "seed_{}"  # a vectorized run's seed n: a whole single-seed run directory


def _train_vectorized_seeds(cfg: DictConfig, run_dir: Path, settings: Settings) -> dict:
    """`train.vectorized_seeds = K`: seeds seed .. seed + K - 1 side by side, each a `SeedRun` in
    `<run dir>/seed_<n>/` (its own env, buffer, exploration, evaluation, checkpoints, logs and config: a run
    directory that rip-eval, rip-export and `resume=` take as any other), their learners stepped as one
    `StackedTD3` and their evaluations run as one rollout (`evaluate_stacked`: each seed on its own resets,
    drawing nothing from the global RNG, as `evaluate`). Each seed draws its initial networks, collection and
    mini-batches from its own RNG stream, seeded as a single run's; the stacked update (the target policy's
    noise) draws from one stream of its own. A seed that stops keeps its slot in the stack; its results are no
    longer read.

    The top `summary.json` holds each seed's."""
    seeds = list(range(cfg.seed, cfg.seed + settings.train.vectorized_seeds))
    single = replace(settings, train=replace(settings.train, vectorized_seeds=1))
    runs, streams = [], []
    for seed in seeds:
        seed_dir = run_dir / SEED_DIR.format(seed)
        seed_cfg = seed_run_config(cfg, seed, seed_dir)
        if not cfg.resume:
            write_seed_run_directory(run_dir, seed_dir, seed_cfg)
        run = SeedRun(seed_cfg, seed_dir, single, None, label=f"seed {seed}: ", resume_dir=run_dir)
        # A resumed seed whose run had stopped on its criterion (or has no frames left) stays as it was.
        if cfg.resume and stop_reason(single, run.progress, False, run_dir):
            run.close()
            continue
        runs.append(run)
        streams.append(RandomStream(torch.get_rng_state()))
    if not runs:
        return vectorized_summary(run_dir, seeds)
    frames = {run.progress.frames for run in runs}
    if len(frames) != 1:
        behind = min(runs, key=lambda run: run.progress.frames)
        raise RunDirectoryError(f"resume = {run_dir}: the seeds' last.pt are at different frames "
                                f"({sorted(frames)}: killed while checkpointing); resume each seed alone, "
                                f"e.g. resume={behind.run_dir}")  # fmt: skip
    stacked = StackedTD3([run.learner for run in runs], settings.train.compile_update)
    # Every seed's evaluation in one rollout: block k of its rows are run k's episodes.
    stacked_eval_env = make_env(cfg, batch_size=(len(runs) * settings.train.eval_episodes,))
    torch.manual_seed(cfg.seed + 1_000_000 + frames.pop())  # the stacked update's stream
    updates = runs[0].progress.updates
    stopped: dict[int, str] = {}
    with sigint_flag() as interrupted:
        while len(stopped) < len(runs):
            batches, samples = [None] * len(runs), [None] * len(runs)
            for k, (run, stream) in enumerate(zip(runs, streams, strict=True)):
                if k not in stopped:
                    with stream:
                        batches[k] = run.collect()
                        samples[k] = run.samples(batches[k])
            learning = [k for k, sample in enumerate(samples) if sample is not None]
            if learning:  # every seed has the same frames: all of them or none past the random frames
                filler = samples[learning[0]]  # a stopped seed's slot learns from any data, unread
                stacks = torch.stack([filler if sample is None else sample for sample in samples], 1).unbind(0)
                logged: dict[str, Tensor] = {}
                for stack in stacks:
                    updates += 1
                    logged.update(stacked.update(stack, updates))
                for k in learning:
                    stacked.copy_to(k, runs[k].learner)
                    runs[k].progress.updates = updates
                    runs[k].losses.update({name: value[k] for name, value in logged.items()})
            evaluated = [None] * len(runs)
            going_on = next(k for k in range(len(runs)) if k not in stopped)
            if runs[going_on].evaluation_due():  # the seeds going on have the same frames and schedule
                evaluated = evaluate_stacked(stacked_eval_env, stacked, [run.evaluation_seed for run in runs])
            for k, (run, stream) in enumerate(zip(runs, streams, strict=True)):
                if k not in stopped:
                    with stream:
                        reason = run.after_learning(batches[k], interrupted.raised, evaluated[k])
                        if reason:
                            stopped[k] = reason
                            run.finish(reason)
    return vectorized_summary(run_dir, seeds)


def seed_run_config(cfg: DictConfig, seed: int, seed_dir: Path) -> DictConfig:
    """Seed `seed`'s config: a single-seed run's (train.vectorized_seeds 1), resuming `seed_dir` if `cfg` resumes."""
    seed_cfg = OmegaConf.merge(cfg, {"seed": seed, "train": {"vectorized_seeds": 1}})
    seed_cfg.resume = str(seed_dir) if cfg.resume else None
    return seed_cfg


def write_seed_run_directory(run_dir: Path, seed_dir: Path, seed_cfg: DictConfig) -> None:
    """`seed_dir/.hydra/`: the seed's config and the run's Hydra choices, as Hydra writes them for a run."""
    hydra_dir = seed_dir / ".hydra"
    hydra_dir.mkdir(parents=True, exist_ok=True)
    write_text(hydra_dir / "config.yaml", OmegaConf.to_yaml(seed_cfg))
    shutil.copyfile(run_dir / ".hydra" / "hydra.yaml", hydra_dir / "hydra.yaml")


def vectorized_summary(run_dir: Path, seeds: list[int]) -> dict:
    """The top `summary.json` of a vectorized run: each seed's `summary.json` by seed."""
    summary = {"seeds": {seed: json.loads((run_dir / SEED_DIR.format(seed) / SUMMARY).read_text()) for seed in seeds}}
    write_json(run_dir / SUMMARY, summary)
    return summary


def resume_from_last_checkpoint(run_dir: Path, learner: Learner, buffer: TensorDictReplayBuffer,
                                env: TransformedEnv) -> Progress:  # fmt: skip
    """Continue `run_dir`'s run exactly: networks, optimizers, buffer, counters, RNG, and its logs cut back."""
    state = checkpoint.load(run_dir / LAST_CHECKPOINT)
    learner.load_agent_state(state)
    buffer.load_state_dict(state["replay_buffer"])
    progress = Progress(**state["progress"])
    torch.set_rng_state(state["torch_rng"])
    env.base_env.set_seed(int(state["env_seed"]))
    # Rows logged after the checkpoint were lost with the process that wrote them; they come again.
    truncate_csv_logs(run_dir / LOG_DIR_NAME, progress.frames)
    return progress


def save_last_checkpoint(run_dir: Path, cfg: DictConfig, learner: Learner, buffer: TensorDictReplayBuffer,
                         progress: Progress) -> None:  # fmt: skip
    """last.pt: the agent, and the buffer, counters and RNG a resume continues from."""
    checkpoint.atomic_save(
        {
            **learner.agent_state(progress.frames),
            "replay_buffer": buffer.state_dict(),
            "progress": vars(progress),
            "torch_rng": torch.get_rng_state(),
            # A resumed run reseeds the env from the counters: new episodes, no repeats.
            "env_seed": cfg.seed + 1 + progress.frames,
            "config": OmegaConf.to_container(cfg, resolve=True),
        },
        run_dir / LAST_CHECKPOINT,
    )


class Schedule:
    """When to evaluate, log and checkpoint: on absolute multiples of each interval, so a resumed run does
    so at the frames an uninterrupted one would (a run preempted more often than it evaluates still does)."""

    def __init__(self, frames: int, settings: Settings) -> None:
        self.every = {"eval": settings.train.eval_every_frames, "log": settings.logger.log_every_frames,
                      "checkpoint": settings.train.checkpoint_every_frames}  # fmt: skip
        self.next = {name: next_multiple(frames, every) for name, every in self.every.items()}

    def due(self, name: str, frames: int) -> bool:
        """Whether `name` is due at `frames`; if so, the next one is scheduled."""
        if frames < self.next[name]:
            return False
        self.next[name] = next_multiple(frames, self.every[name])
        return True


class TrainingMeter:
    """The counters of `Progress` a batch moves, the wall time, the progress bar and the logged scalars."""

    def __init__(self, settings: Settings, progress: Progress, show_bar: bool = True) -> None:
        self.settings, self.progress = settings, progress
        self.started = self.last_tick = time.perf_counter()
        self.frames_at_start = progress.frames
        self.last_log = (self.started, progress.frames)
        self.returns_since_log: list[float] = []
        self.bar = tqdm(total=settings.train.max_frames, initial=progress.frames, unit="frames", file=sys.stdout,
                        mininterval=2.0, disable=not show_bar)  # fmt: skip

    def add_batch(self, batch: TensorDictBase) -> None:
        """Count a collector batch [num_envs, T]. The stopping rule's window counts only episodes from the
        seed's reset: the env marks the curriculum's (`curriculum_start`)."""
        progress = self.progress
        finished = batch["next", "done"].squeeze(-1)
        progress.episodes += int(finished.sum())
        from_seed_reset = (finished & ~batch["curriculum_start"].squeeze(-1)).reshape(-1)
        progress.frames += batch.numel()
        new_returns = batch["next", "episode_reward"].reshape(-1)[from_seed_reset].tolist()
        self.returns_since_log.extend(new_returns)
        progress.recent_returns = (progress.recent_returns + new_returns)[-self.settings.train.window :]

    def tick(self) -> None:
        now = time.perf_counter()
        self.progress.elapsed_s += now - self.last_tick
        self.last_tick = now

    def log_evaluation(self, logger: RunLogger, eval_return: float) -> None:
        progress = self.progress
        logger.log_scalar("eval/return", eval_return, step=progress.frames)
        logger.log_scalar("eval/success_rate", progress.last_eval_success, step=progress.frames)
        logger.log_scalar("eval/elapsed_s", progress.elapsed_s, step=progress.frames)

    def log_training(self, logger: RunLogger, losses: dict[str, Tensor]) -> None:
        progress, frames = self.progress, self.progress.frames
        for name, value in losses.items():
            logger.log_scalar(f"train/{name}", value.item(), step=frames)
        if self.returns_since_log:
            mean_return = sum(self.returns_since_log) / len(self.returns_since_log)
            logger.log_scalar("train/episode_return", mean_return, step=frames)
            self.returns_since_log.clear()
        window_mean = progress.window_mean(self.settings.train.window)
        logger.log_scalar("train/window_mean_return", max(window_mean, -1e9), step=frames)
        logger.log_scalar("train/episodes", progress.episodes, step=frames)
        # env steps per second since the previous log line (the compile warm-up stays in its own interval)
        logger.log_scalar("train/fps", (frames - self.last_log[1]) / (self.last_tick - self.last_log[0]), step=frames)
        self.last_log = (self.last_tick, frames)

    def show(self, frames: int) -> None:
        progress = self.progress
        self.bar.update(frames)
        self.bar.set_postfix(
            episodes=progress.episodes,
            window_return=f"{progress.window_mean(self.settings.train.window):.1f}",
            eval_success=f"{progress.last_eval_success:.2f}",
            steps_s=f"{(progress.frames - self.frames_at_start) / (time.perf_counter() - self.started):.0f}",
        )

    def close(self) -> None:
        self.bar.close()


def stop_reason(settings: Settings, progress: Progress, interrupted: bool, run_dir: Path) -> str:
    """Why the run stops after this batch ("" to go on): the seed's window criterion first, as in Table II."""
    train_settings = settings.train
    window_mean = progress.window_mean(train_settings.window)
    if window_mean >= train_settings.stop_return:
        return f"window mean return {window_mean:.1f} >= {train_settings.stop_return} (the seed's criterion)"
    if progress.last_eval_success >= train_settings.stop_success_rate:
        return f"evaluation success rate {progress.last_eval_success:.2f} >= {train_settings.stop_success_rate}"
    if progress.episodes >= train_settings.max_episodes:
        return f"reached max_episodes = {train_settings.max_episodes}"
    if progress.frames >= train_settings.max_frames:
        return f"reached max_frames = {train_settings.max_frames}"
    if interrupted:
        return "interrupted (SIGINT); resume with resume=" + str(run_dir)
    return ""


class _Flag:
    raised = False


@contextmanager
def sigint_flag() -> Iterator[_Flag]:
    """Ctrl-C sets `flag.raised` instead of raising: the run stops after its batch and checkpoints first."""
    flag = _Flag()

    def on_sigint(signum, frame) -> None:
        flag.raised = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def run_summary(reason: str, progress: Progress) -> dict:
    """`summary.json`: the stop reason and counters, the wall time, the best evaluation, versions, commit."""
    source = Path(__file__).resolve().parent
    git = subprocess.run(["git", "-C", str(source), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return {
        "stop_reason": reason,
        "frames": progress.frames,
        "episodes": progress.episodes,
        "updates": progress.updates,
        "minutes": progress.elapsed_s / 60.0,
        "best_eval_return": progress.best_eval_return,
        "last_eval_success": progress.last_eval_success,
        "first_full_success_frames": progress.first_full_success_frames,
        "versions": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torchrl": importlib.metadata.version("torchrl"),
            "tensordict": importlib.metadata.version("tensordict"),
        },
        "commit": git.stdout.strip() if git.returncode == 0 else None,
    }


@hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
def hydra_main(cfg: DictConfig) -> float:
    """Returns the run's frames to its first evaluation that succeeded on every episode (twice
    train.max_frames if it never did): the objective a hyperparameter search minimizes (README: Optuna)."""
    end_with_launcher()
    try:
        summary = train(cfg)
    except RipError as error:
        remove_unused_run_directory(cfg)
        raise SystemExit(f"rip-train: error: {error}") from None
    per_seed = summary["seeds"].values() if "seeds" in summary else [summary]
    frames = [seed["first_full_success_frames"] for seed in per_seed]
    # a vectorized run: the mean over its seeds
    return sum(float(f if f is not None else 2 * cfg.train.max_frames) for f in frames) / len(frames)


@quiet_on_broken_pipe
def main() -> None:
    run_hydra_cli("rip-train", hydra_main, config_name="config")


if __name__ == "__main__":
    main()
